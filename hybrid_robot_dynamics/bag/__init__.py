"""rosbag2 bags in MCAP storage, as ``ros2 bag record -s mcap`` writes them.

Layers (imports go one way): :mod:`.errors`; :mod:`.layout` (``metadata.yaml``, QoS
dictionaries); :mod:`.writer` / :mod:`.reader` (MCAP files through the ``mcap`` library; only
the Message records of a chunk are packed and unpacked here, with numpy, in bulk; no rclpy);
:mod:`..msgtypes` (checked type names, ``ros2msg`` schema text and type hashes from the
installed ``.msg`` files, found through the ament index);
:mod:`..codec` (the setpoint codec and the output encoder, shared with the node; no rclpy);
then the verbs :mod:`.process` and :mod:`.info` (no DDS) and :mod:`.record` and :mod:`.play`
(rclpy). :mod:`.cli` registers the verbs on the package's command line.

Only :mod:`.record` and :mod:`.play` import rclpy, and only when they run. Nothing here
imports :mod:`..ros`.
"""
