"""``flap_sim.ros_util.events_executor``: the executor of the nodes that take a flight's
messages (controller, recorder, ``flap fly``'s own node; their own tests check they use it),
and its way back."""

import pytest


@pytest.mark.ros
def test_the_events_executor_delivers_messages_and_single_puts_it_back(monkeypatch):
    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import Float64

    from flap_sim.ros_util import events_executor

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        executor = events_executor(ctx)
        assert type(executor).__name__ == 'EventsExecutor'
        node = rclpy.create_node('events_probe', context=ctx)
        got: list[float] = []
        node.create_subscription(Float64, 'probe', lambda m: got.append(m.data), 10)
        pub = node.create_publisher(Float64, 'probe', 10)
        executor.add_node(node)
        for k in range(50):
            pub.publish(Float64(data=float(k)))
            executor.spin_once(timeout_sec=0.1)
            if len(got) >= 3:
                break
        assert len(got) >= 3 and got == sorted(got), got
        executor.shutdown()
        node.destroy_node()
        monkeypatch.setenv('FLAP_EXECUTOR', 'single')
        assert events_executor(ctx) is None
    finally:
        rclpy.try_shutdown(context=ctx)

