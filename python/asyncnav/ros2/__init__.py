"""ROS 2 around the flight runtime: the policy node (:mod:`asyncnav.ros2.policy_node`), a
lockstep simulator node (:mod:`asyncnav.ros2.sim_node`), message conversions
(:mod:`asyncnav.ros2.messages`) and bags (:mod:`asyncnav.ros2.bag`). The nodes need the
``ros2`` extra (``pip install 'asyncnav[ros2]'``); the message conversions and bags need only
rosbags' message classes or rclpy's."""


def make_executor():
    """A SingleThreadedExecutor: each node spins on its own (:func:`spin_each`). rclpy's
    MultiThreadedExecutor kept the GIL in its futures loop here, and a lockstep tick's round
    trip took 0.5-2 s instead of about 1 ms."""
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def spin_each(nodes) -> list:
    """Spin every node on its own executor in its own daemon thread; returns the executors
    (call ``shutdown()`` on each to stop)."""
    import threading

    executors = []
    for node in nodes:
        executor = make_executor()
        executor.add_node(node)
        threading.Thread(target=executor.spin, name=f"spin-{node.get_name()}", daemon=True).start()
        executors.append(executor)
    return executors
