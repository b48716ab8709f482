"""MCAP in and out: ROS 2 message definitions, the JointState CDR codec, a bulk writer and a fast scanner.

Named like the ``mcap`` library it builds on; inside this package ``import mcap`` still means
that library (imports are absolute).
"""
