"""The ROS 2 stack imports and two in-process nodes exchange a Float64 over real DDS."""

import time

import rclpy  # a hard dependency: a missing or broken install must fail here, not skip


def test_two_nodes_exchange_float64_over_dds():
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        talker = rclpy.create_node("smoke_talker", context=context)
        listener = rclpy.create_node("smoke_listener", context=context)
        received = []
        listener.create_subscription(Float64, "/smoke/value", lambda m: received.append(m.data),
                                     10)
        pub = talker.create_publisher(Float64, "/smoke/value", 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(talker)
        executor.add_node(listener)
        deadline = time.monotonic() + 20.0
        k = 0
        while not received and time.monotonic() < deadline:
            pub.publish(Float64(data=1.5 + k))
            k += 1
            executor.spin_once(timeout_sec=0.05)
        assert received, "no Float64 arrived over DDS within 20 s"
        assert received[0] >= 1.5 and (received[0] - 1.5) == int(received[0] - 1.5)
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_rmw_is_fast_dds():
    from rclpy.utilities import get_rmw_implementation_identifier

    assert get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
