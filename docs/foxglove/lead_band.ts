// Foxglove / Lichtblick user script: the lead state's 2-sigma bands, the gap's from
// pose.covariance[0] [m] and the relative speed's from twist.covariance[0] [m/s] of
// /acc/lead (nav_msgs/Odometry, frame ego_front_bumper).
import { Input } from "./types";

export const inputs = ["/acc/lead"];
export const output = "/studio_script/lead_band";

type Band = {
  header: { stamp: { sec: number; nsec: number }; frame_id: string };
  gap_lower: number;
  gap_upper: number;
  relative_speed_lower: number;
  relative_speed_upper: number;
};

export default function script(event: Input<"/acc/lead">): Band {
  const m = event.message;
  const sd = Math.sqrt(Math.max(m.pose.covariance[0] ?? 0, 0));
  const sv = Math.sqrt(Math.max(m.twist.covariance[0] ?? 0, 0));
  const d = m.pose.pose.position.x;
  const v = m.twist.twist.linear.x;
  return {
    header: { stamp: m.header.stamp, frame_id: m.header.frame_id },
    gap_lower: d - 2 * sd,
    gap_upper: d + 2 * sd,
    relative_speed_lower: v - 2 * sv,
    relative_speed_upper: v + 2 * sv,
  };
}
