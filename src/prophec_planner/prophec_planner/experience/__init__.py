"""Experience: what the robot has seen, kept in a store, and the prior that learns from it.

- ``store``: the ``ExperienceStore`` Protocol, its record types (``ContainerCheck``, ``RoomEntry``)
  and answers (``ContextCount``, ``Sighting``, ``StoreInfo``), ``ExperienceStoreError``.
- ``sqlite_store``: ``open_store(path, read_only=False)``, the SQLite implementation (``None`` or
  ``":memory:"``: in memory, the same SQL).
- ``recorder``: ``ExperienceRecorder(store, home_id)``: ``begin`` / ``observe(graph, time_s)`` /
  ``finish`` turn observed scene graphs into records (the runner and the planner node call it).
- ``prior``: ``ExperiencePrior(base, store, temperature, ExperienceConfig(...))``, a ``priors.Prior``;
  ``start_episode(home_id, time_s)`` for the memory of this home.
- ``counting``: the plain-Python counting twin of the store's SQL (tests compare the two).
- ``cli``: ``prophec_experience info|export|reset --store PATH``.

Methods ``prophec_exp_<prior>`` / ``prophec_plus_exp_<prior>`` (``methods.METHODS``, ``experience``
True) get an ``ExperiencePrior`` from ``factory.make_planner(..., store=...)``.
"""
