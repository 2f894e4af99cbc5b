// Foxglove / Lichtblick user script (simulation bags only): the true relative speed,
// the lead's speed minus the ego's [m/s], the two odometry messages of one frame paired
// by their stamp. It returns nothing until both of a frame have arrived, which the
// viewer reports as "did not produce a message".
import { Input } from "./types";

export const inputs = ["/ground_truth/lead/odom", "/vehicle/odom"];
export const output = "/studio_script/truth_relative_speed";

type Out = {
  header: { stamp: { sec: number; nsec: number }; frame_id: string };
  relative_speed: number;
};

// the speeds of frames seen on one of the two topics so far, by stamp
const pending = new Map<string, { lead?: number; ego?: number }>();

export default function script(
  event: Input<"/ground_truth/lead/odom"> | Input<"/vehicle/odom">,
): Out | undefined {
  const m = event.message;
  const key = `${m.header.stamp.sec}.${m.header.stamp.nsec}`;
  const entry = pending.get(key) ?? {};
  if (event.topic === "/vehicle/odom") {
    entry.ego = m.twist.twist.linear.x;
  } else {
    entry.lead = m.twist.twist.linear.x;
  }
  if (entry.lead === undefined || entry.ego === undefined) {
    pending.set(key, entry);
    if (pending.size > 100) {
      // a frame whose partner never came (a dropped message): forget the oldest
      pending.delete(pending.keys().next().value as string);
    }
    return undefined;
  }
  pending.delete(key);
  return {
    header: { stamp: m.header.stamp, frame_id: m.header.frame_id },
    relative_speed: entry.lead - entry.ego,
  };
}
