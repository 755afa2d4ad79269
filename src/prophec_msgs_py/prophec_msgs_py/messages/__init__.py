"""The versioned JSON message contract (payloads of ``std_msgs/String.data``).

Where things live: ``limits`` (what the contract allows), ``codec`` (the strict, bounded encoder and
decoder derived from type hints, the message base and registry), ``types`` (every message),
``graph_sync`` (snapshots, deltas and the gap-detecting receiver). This namespace is the public API
that nodes, bag tools and tests use (``messages.decode``, ``messages.SearchRequest``, ...).
"""

from prophec_msgs_py.messages.codec import MESSAGE_TYPES as MESSAGE_TYPES
from prophec_msgs_py.messages.codec import Message as Message
from prophec_msgs_py.messages.codec import MessageError as MessageError
from prophec_msgs_py.messages.codec import SequenceGapError as SequenceGapError
from prophec_msgs_py.messages.codec import decode as decode
from prophec_msgs_py.messages.codec import describe as describe
from prophec_msgs_py.messages.codec import encode as encode
from prophec_msgs_py.messages.codec import to_wire as to_wire
from prophec_msgs_py.messages.graph_sync import SceneGraphReceiver as SceneGraphReceiver
from prophec_msgs_py.messages.graph_sync import apply_update as apply_update
from prophec_msgs_py.messages.graph_sync import delta_between as delta_between
from prophec_msgs_py.messages.graph_sync import snapshot_of as snapshot_of
from prophec_msgs_py.messages.graph_sync import start_room_of as start_room_of
from prophec_msgs_py.messages.limits import BELIEF_SUM_TOLERANCE as BELIEF_SUM_TOLERANCE
from prophec_msgs_py.messages.limits import INT64_MAX as INT64_MAX
from prophec_msgs_py.messages.limits import INT64_MIN as INT64_MIN
from prophec_msgs_py.messages.limits import MAX_DEPTH as MAX_DEPTH
from prophec_msgs_py.messages.limits import MAX_EDGES as MAX_EDGES
from prophec_msgs_py.messages.limits import MAX_EXCERPT_CHARS as MAX_EXCERPT_CHARS
from prophec_msgs_py.messages.limits import MAX_ID_LENGTH as MAX_ID_LENGTH
from prophec_msgs_py.messages.limits import MAX_ITEMS as MAX_ITEMS
from prophec_msgs_py.messages.limits import MAX_LABEL_LENGTH as MAX_LABEL_LENGTH
from prophec_msgs_py.messages.limits import MAX_NODES as MAX_NODES
from prophec_msgs_py.messages.limits import MAX_PAYLOAD_BYTES as MAX_PAYLOAD_BYTES
from prophec_msgs_py.messages.limits import MAX_PAYLOAD_BYTES_BY_MESSAGE as MAX_PAYLOAD_BYTES_BY_MESSAGE
from prophec_msgs_py.messages.limits import max_payload_bytes as max_payload_bytes
from prophec_msgs_py.messages.limits import MAX_POLYGON_POINTS as MAX_POLYGON_POINTS
from prophec_msgs_py.messages.limits import MAX_QUOTED_CHARS as MAX_QUOTED_CHARS
from prophec_msgs_py.messages.limits import MAX_STRING_LENGTH as MAX_STRING_LENGTH
from prophec_msgs_py.messages.limits import SCHEMA_PREFIX as SCHEMA_PREFIX
from prophec_msgs_py.messages.limits import SCHEMA_VERSION as SCHEMA_VERSION
from prophec_msgs_py.messages.limits import Bounds as Bounds
from prophec_msgs_py.messages.limits import Count as Count
from prophec_msgs_py.messages.limits import Id as Id
from prophec_msgs_py.messages.limits import Label as Label
from prophec_msgs_py.messages.limits import Length as Length
from prophec_msgs_py.messages.limits import MaybeId as MaybeId
from prophec_msgs_py.messages.limits import Metres as Metres
from prophec_msgs_py.messages.limits import Probability as Probability
from prophec_msgs_py.messages.limits import Seconds as Seconds
from prophec_msgs_py.messages.limits import Seed as Seed
from prophec_msgs_py.messages.limits import Text as Text
from prophec_msgs_py.messages.types import Arrival as Arrival
from prophec_msgs_py.messages.types import CancelRequest as CancelRequest
from prophec_msgs_py.messages.types import DecisionLike as DecisionLike
from prophec_msgs_py.messages.types import EpisodeStatus as EpisodeStatus
from prophec_msgs_py.messages.types import ErrorReport as ErrorReport
from prophec_msgs_py.messages.types import GoalAck as GoalAck
from prophec_msgs_py.messages.types import LeafGoal as LeafGoal
from prophec_msgs_py.messages.types import MapFloor as MapFloor
from prophec_msgs_py.messages.types import MapInfo as MapInfo
from prophec_msgs_py.messages.types import MAX_FLOORS as MAX_FLOORS
from prophec_msgs_py.messages.types import Observation as Observation
from prophec_msgs_py.messages.types import SceneGraphUpdate as SceneGraphUpdate
from prophec_msgs_py.messages.types import SearchRequest as SearchRequest
from prophec_msgs_py.messages.types import SnapshotRequest as SnapshotRequest
from prophec_msgs_py.messages.types import UpdateKind as UpdateKind
