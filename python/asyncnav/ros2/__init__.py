"""ROS 2 around the flight runtime: the policy node (:mod:`asyncnav.ros2.policy_node`), a
lockstep simulator node (:mod:`asyncnav.ros2.sim_node`), message conversions
(:mod:`asyncnav.ros2.messages`) and bags (:mod:`asyncnav.ros2.bag`). The nodes need the
``ros2`` extra (``pip install 'asyncnav[ros2]'``); the message conversions and bags need only
rosbags' message classes or rclpy's."""


def make_executor():
    """The executor the nodes spin on: a three-thread MultiThreadedExecutor, so the policy
    node's perception callback runs beside its control callbacks and a simulator's. (rclpy's
    EventsExecutor, faster per message, stalled the lockstep flights here.)"""
    from rclpy.executors import MultiThreadedExecutor

    return MultiThreadedExecutor(num_threads=3)
