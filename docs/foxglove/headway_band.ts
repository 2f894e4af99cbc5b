// Foxglove / Lichtblick user script: the estimate's 2-sigma band,
// p_k +- 2 sqrt(Var p_k), the variance being the x-x entry of the covariance of
// /perception/headway (geometry_msgs/PoseWithCovarianceStamped). Metres.
import { Input } from "./types";

export const inputs = ["/perception/headway"];
export const output = "/studio_script/headway_band";

type Band = {
  header: { stamp: { sec: number; nsec: number }; frame_id: string };
  lower: number;
  upper: number;
};

export default function script(event: Input<"/perception/headway">): Band {
  const m = event.message;
  const sigma = Math.sqrt(Math.max(m.pose.covariance[0] ?? 0, 0));
  const x = m.pose.pose.position.x;
  return {
    header: { stamp: m.header.stamp, frame_id: m.header.frame_id },
    lower: x - 2 * sigma,
    upper: x + 2 * sigma,
  };
}
