"""rosbag2 MCAP bags without ROS: write, read, decode, analyse (numpy, PyYAML, zstandard only; never rclpy).

``interfaces``           message types of the loop's topics, their .msg definitions and type hashes
``metadata``             offered QoS profiles and metadata.yaml (TypedDicts)
``records``              MCAP records: the chunked file writer, opcodes
``cdr``                  the one JointState codec (the other codecs re-exported from cdr_messages)
``cdr_messages``         the Float64MultiArray (commands, sample stamp) and DiagnosticArray codecs
``joint_reader``         one joint out of serialized JointStates: a message, a batch of one layout, a bag
``writer``               BagWriter: records on its own thread, flushed every flush_period
``writer_files``         the writer thread's MCAP files: the open one, the closed ones, splitting
``trajectory_bag``       write_trajectory_bag: a sampled trajectory as a bag (tests, demos)
``reader``               read_bag: any rosbag2 MCAP bag, split or truncated
``analysis``             a bag's verdict: envelope, theory, agreement (no argparse, no plots)
``analysis_parameters``  the loop parameters of an analysis: the bag's /diagnostics or a config
"""

from sdfric_ros.bags.cdr import (JointSeries, JointStateSample, decode_diagnostic_array, decode_joint_state,
                                 encode_diagnostic_array, encode_joint_state, joint_state_encoder)
from sdfric_ros.bags.interfaces import (CLOCK, DIAGNOSTIC_ARRAY, FLOAT64_MULTI_ARRAY, JOINT_STATE, TOPIC_TYPES,
                                        message_definition, type_description_hash)
from sdfric_ros.bags.joint_reader import joint_series
from sdfric_ros.bags.metadata import RELIABLE, QosProfile
from sdfric_ros.bags.reader import BagContents, TopicInfo, find_mcaps, read_bag
from sdfric_ros.bags.trajectory_bag import write_trajectory_bag
from sdfric_ros.bags.writer import BagWriter
from sdfric_ros.core.errors import BagError, BagWriteError

__all__ = ["JointSeries", "JointStateSample", "decode_diagnostic_array", "decode_joint_state",
           "encode_diagnostic_array", "encode_joint_state", "joint_series", "joint_state_encoder", "CLOCK",
           "DIAGNOSTIC_ARRAY", "FLOAT64_MULTI_ARRAY", "JOINT_STATE", "TOPIC_TYPES", "message_definition",
           "type_description_hash", "RELIABLE", "QosProfile", "BagContents", "TopicInfo", "find_mcaps", "read_bag",
           "BagWriter", "write_trajectory_bag", "BagError", "BagWriteError"]
