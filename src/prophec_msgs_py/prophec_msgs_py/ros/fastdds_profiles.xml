<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profiles of the prophec node processes (prophec_msgs_py.ros.process_memory).

     Readers: DYNAMIC history memory, so a sample's payload buffer is freed once the node has taken
     it. The rmw's own default (PREALLOCATED_WITH_REALLOC) keeps every buffer a reader ever grew:
     after a flood of 4 MiB snapshots, depth x 4 MiB per scene-graph reader stays resident for good.
     Writers keep the rmw's default (PREALLOCATED_WITH_REALLOC): their latched histories are the
     episode's and are meant to stay. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_reader profile_name="prophec_reader" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
  <data_writer profile_name="prophec_writer" is_default_profile="true">
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
</profiles>
