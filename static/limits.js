// One evaluator for limits, used by the readouts and the charts alike (a value the charts draw
// red is a value the readouts colour red): "ok", "warn" (within 10 % of a limit, or G off its
// command by more than the machine's tolerance), "alarm" (beyond a limit).

const WARN_SHARE = 0.9;

export function machineLimits(machine) {
  const axes = {};
  for (const axis of machine.axes) {
    axes[axis.name] = {
      min: axis.min_deg,
      max: axis.max_deg,
    };
  }
  const arm = machine.axes[0];
  return {
    maxG: machine.max_g,
    gTolerance: machine.max_corner_deviation_g,
    armMaxRpm: arm.max_vel_deg_s / 6, // 360 deg a turn, 60 s a minute
    axes,
  };
}

// A value against an upper bound (and a lower one, if given; null: unbounded).
export function rangeLevel(value, { min = null, max = null } = {}) {
  if (!Number.isFinite(value)) return "ok";
  if ((max !== null && value > max) || (min !== null && value < min)) return "alarm";
  if (max !== null && min !== null) {
    const mid = (max + min) / 2;
    const half = (max - min) / 2;
    return Math.abs(value - mid) > WARN_SHARE * half ? "warn" : "ok";
  }
  if (max !== null && max > 0 && value > WARN_SHARE * max) return "warn";
  return "ok";
}

// |value| against a magnitude limit (speeds, both directions).
export function magnitudeLevel(value, limit) {
  return rangeLevel(Math.abs(value), { max: limit });
}

// Felt G: beyond the machine's max G (or above the plan's peak by more than the tolerance: an
// abort may never raise G) is an alarm; off the command by more than the tolerance, a warning.
export function gLevel(g, gCmd, limits, planPeak = null) {
  if (!Number.isFinite(g)) return "ok";
  if (g > limits.maxG) return "alarm";
  if (planPeak !== null && g > planPeak + limits.gTolerance) return "alarm";
  if (gCmd !== null && gCmd !== undefined && Math.abs(g - gCmd) > limits.gTolerance) return "warn";
  return "ok";
}
