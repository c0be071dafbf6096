"""Child process for test_workspace: publish FlightState messages once a subscriber matches."""

import sys
import time

import rclpy

from flap_msgs.msg import FlightState


def main() -> int:
    """Publish ``count`` numbered FlightState messages on ``topic`` after matching, then exit."""
    topic, count = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('flight_state_publisher')
    pub = node.create_publisher(FlightState, topic, 10)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            return 3
        rclpy.spin_once(node, timeout_sec=0.02)
    for i in range(count):
        msg = FlightState()
        msg.header.frame_id = 'world'
        msg.x = float(i)
        msg.z = -1.5
        msg.vx = 11.0
        msg.joint_angles = [0.1, 0.2, 0.3]
        msg.reason = f'message {i}'
        pub.publish(msg)
        time.sleep(0.02)
    # linger so that reliable delivery completes before the participant goes away
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
