"""A learned herding leader on the Robotarium (written out by `swarm export robotarium`).

The leaders pick one of eight headings from the exported set network (greedy on its Q values,
the whole state seen, as `agents::policy::Greedy`); the followers flee from every leader within
delta by eq. 7 (docs/model.md). One model step holds those velocities for
`iterations_per_step` Robotarium iterations, each through the rps barrier certificate (the
paper arena's walls), the single-integrator to unicycle mapping and a wheel-speed limit.

Frames: the paper frame is [0, width] x [0, height] (metres), the rps frame is the paper frame
minus (width/2, height/2). A robot's herding position is its single-integrator point. Robot
order everywhere: leaders first, then followers.

    python3 main.py                    the experiment: figure, real time, EXPORT["start"]
    python3 main.py --starts FILE.json [--horizon T]
                                       headless, one episode per start, one JSON line each
    python3 main.py --forward FILE.json
                                       the network's Q values of each state, one JSON line each
"""
import contextlib
import json
import math
import sys

import numpy as np

try:  # the Robotarium's package; --forward needs numpy only
    import rps.robotarium as robotarium
    from rps.utilities import barrier_certificates as _barriers
    from rps.utilities.controllers import create_si_position_controller
    from rps.utilities.transformations import create_si_to_uni_mapping
except ImportError as _e:  # reported when a Robotarium is needed
    robotarium, _RPS_MISSING = None, _e

EXPORT = None  # __SWARM_EXPORT__

HEADINGS = 8
D = 0.7071067811865476  # agents::model::heading_dir: exact diagonals
DIRS = np.array([(1, 0), (D, D), (0, 1), (-D, D), (-1, 0), (-D, -D), (0, -1), (D, -D)], dtype=float)
FOLLOWER_FEATURES = 8  # agents/src/nets/set_views.rs
GLOBAL_FEATURES = 9
STRICT_OFFSET = 0.025  # the current Robotarium's collider: this far ahead of the centre,
STRICT_DIAMETER = 0.135  # this wide
ERROR_KEYS = {  # our name: (PyPI rps key, current Robotarium key)
    "boundary": ("boundary", "robots_outside_boundaries"),
    "collision": ("collision", "robots_too_close"),
    "actuator": ("actuator", "exceeded_actuator_limits"),
}


class UsageError(Exception):
    """A problem with the input: reported on one line, exit code 2."""


# ---------------------------------------------------------------- the export

def check_export(ex):
    """Raises UsageError unless `ex` is a usable export; returns it."""
    if ex is None:
        raise UsageError("this main.py has no EXPORT: write it with `swarm export robotarium`")
    try:
        net, h, rb = ex["network"], ex["herding"], ex["robot"]
        if net.get("kind") != "sets":
            raise UsageError(f"network kind {net.get('kind')!r} is not supported: this script runs only "
                             "the set network (kind \"sets\")")
        L, F = int(h["leaders"]), int(h["followers"])
        if L < 1 or F < 1:
            raise UsageError(f"the export has {L} leaders and {F} followers: need at least one of each")
        want = param_count(int(net["embed"]), int(net["hidden"]))
        if len(net["params"]) != want:
            raise UsageError(f"the network has {len(net['params'])} parameters, expected {want} for "
                             f"embed {net['embed']} and hidden {net['hidden']}")
        for key in ("width", "height", "delta", "leader_speed", "follower_speed_cap", "herd_radius", "horizon"):
            float(h[key])
        for key in ("dt", "iterations_per_step", "projection_distance", "barrier_gain", "safety_radius",
                    "magnitude_limit", "waypoint_gain", "waypoint_speed", "arrival_error",
                    "waypoint_iterations", "max_wheel_velocity", "wheel_radius", "base_length",
                    "angular_velocity_limit"):
            float(rb[key])
        if len(ex["staging"]) != L + F or any(len(p) != 3 for p in ex["staging"]):
            raise UsageError(f"the export's staging has {len(ex['staging'])} poses, expected {L + F} [x, y, theta]")
        check_start(ex["start"], ex, "the export's start")
    except (KeyError, TypeError, ValueError) as e:
        raise UsageError(f"the export is malformed: {type(e).__name__} {e}") from None
    return ex


def check_start(s, ex, name):
    """Raises UsageError unless `s` holds the export's numbers of leaders and followers."""
    h = ex["herding"]
    if not isinstance(s, dict):
        raise UsageError(f"{name} is not an object with \"leaders\" and \"followers\"")
    for key, n in (("leaders", int(h["leaders"])), ("followers", int(h["followers"]))):
        pts = s.get(key)
        if not isinstance(pts, list) or len(pts) != n:
            got = len(pts) if isinstance(pts, list) else "no"
            raise UsageError(f"{name} has {got} {key}, the export has {n}")
        for p in pts:
            if not (isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in p)):
                raise UsageError(f"{name}: {key} entry {p!r} is not a point [x, y] of finite numbers")


# ---------------------------------------------------------------- the network

def param_count(embed, hidden):
    """agents::nets::SetNet::param_count."""
    return FOLLOWER_FEATURES * embed + embed + (2 * embed + GLOBAL_FEATURES) * hidden + hidden + hidden * HEADINGS + HEADINGS


class SetNet:
    """agents::nets::SetNet in float64: W_e, b_e, W_h, b_h, W_o, b_o, row-major, inputs along rows."""

    def __init__(self, net):
        e, h = int(net["embed"]), int(net["hidden"])
        p = np.asarray(net["params"], dtype=np.float64)
        cuts = np.cumsum([FOLLOWER_FEATURES * e, e, (2 * e + GLOBAL_FEATURES) * h, h, h * HEADINGS, HEADINGS])
        we, be, wh, bh, wo, bo = np.split(p, cuts[:-1])
        self.we, self.be = we.reshape(FOLLOWER_FEATURES, e), be
        self.wh, self.bh = wh.reshape(2 * e + GLOBAL_FEATURES, h), bh
        self.wo, self.bo = wo.reshape(h, HEADINGS), bo
        self.embed = e

    def forward(self, rows, glob):
        """The eight outputs (mirrored frame) of one view: followers' rows (F x 8), globals (9)."""
        z = np.maximum(rows @ self.we + self.be, 0.0)  # the shared ReLU embedding
        if len(rows):
            mean, mx = z.mean(axis=0), z.max(axis=0)  # embeddings are >= 0: a max from 0 is the max
        else:
            mean = mx = np.zeros(self.embed)
        pooled = np.concatenate([mean, mx, glob])
        hid = np.maximum(pooled @ self.wh + self.bh, 0.0)
        return hid @ self.wo + self.bo


def frame_flips(h):
    """agents::model::Frame::of: mirror x (y) when the anchor lies right of (above) the middle."""
    return h["anchor"][0] > 0.5 * h["width"], h["anchor"][1] > 0.5 * h["height"]


def mirror(q, flips, h):
    """Frame::point: a point in the mirrored frame (its own inverse)."""
    return np.array([h["width"] - q[0] if flips[0] else q[0], h["height"] - q[1] if flips[1] else q[1]])


def mirror_heading(k, flips):
    """Frame::heading: heading k in the other frame (its own inverse)."""
    k %= HEADINGS
    if flips[0]:
        k = (HEADINGS + 4 - k) % HEADINGS
    if flips[1]:
        k = (HEADINGS - k) % HEADINGS
    return k


def encode(leader, followers, h):
    """set_views::encode: the followers' rows and the globals of one leader, mirrored frame."""
    flips = frame_flips(h)
    a, l = mirror(h["anchor"], flips, h), mirror(leader, flips, h)
    rows = np.zeros((len(followers), FOLLOWER_FEATURES))
    for j, f in enumerate(followers):
        f = mirror(f, flips, h)
        d, g = f - l, f - a
        dn, gn = math.hypot(d[0], d[1]), math.hypot(g[0], g[1])
        inside = 1.0 if dn <= h["delta"] else 0.0
        out = 1.0 if gn > h["herd_radius"] else 0.0
        rows[j] = [d[0], d[1], dn, g[0], g[1], gn, inside, out]
    la = l - a
    glob = np.array([la[0], la[1], math.hypot(la[0], la[1]), l[0], h["width"] - l[0], l[1], h["height"] - l[1], a[0], a[1]])
    return rows, glob


_NETS = {}


def q_values(P_leaders, P_followers, leader_index, export=None):
    """Q of each heading of leader `leader_index` (world heading order, as SetNet::heading_values):
    the whole state is seen, the other leaders are not part of the set network's input."""
    ex = EXPORT if export is None else export
    net = _NETS.get(id(ex))
    if net is None:
        net = _NETS[id(ex)] = (ex, SetNet(ex["network"]))  # the export is kept alive with its net
    h = ex["herding"]
    rows, glob = encode(np.asarray(P_leaders[leader_index], float), np.asarray(P_followers, float).reshape(-1, 2), h)
    q = net[1].forward(rows, glob)
    flips = frame_flips(h)
    return np.array([q[mirror_heading(k, flips)] for k in range(HEADINGS)])


# ---------------------------------------------------------------- the herding model

def follower_step(f, leaders, h):
    """Eq. 7 summed over the leaders within delta, capped (agents::model::follower_velocity):
    the displacement of one model step."""
    v = np.zeros(2)
    for l in leaders:
        d = f - l
        d2 = d[0] * d[0] + d[1] * d[1]
        if 0.0 < d2 <= h["delta"] * h["delta"]:
            v += d / d2
    cap = h["follower_speed_cap"]
    n2 = v[0] * v[0] + v[1] * v[1]
    return v * (cap / math.sqrt(n2)) if n2 > cap * cap else v


def desired_velocities(P, ex, step_time):
    """2 x N velocities (m/s) of one model step from the paper-frame points P (N x 2)."""
    h = ex["herding"]
    L = int(h["leaders"])
    leaders, dxi = P[:L], np.zeros((2, len(P)))
    for i in range(L):
        k = int(np.argmax(q_values(leaders, P[L:], i, ex)))  # first maximum on ties
        dxi[:, i] = h["leader_speed"] * DIRS[k] / step_time
    for j in range(L, len(P)):
        dxi[:, j] = follower_step(P[j], leaders, h) / step_time
    return dxi


# ---------------------------------------------------------------- the robots

class Swarm:
    """A Robotarium and the per-iteration pipeline: barrier, unicycle mapping, wheel limit.

    get_poses is called exactly once before each step: the last poses read are kept until the
    next step, so the arrival check and the first herding step share one read."""

    def __init__(self, r, ex):
        rb, h = ex["robot"], ex["herding"]
        self.r, self.rb, self.n = r, rb, int(h["leaders"]) + int(h["followers"])
        self.w, self.h = float(h["width"]), float(h["height"])
        self.offset = np.array([self.w / 2, self.h / 2])
        walls = np.array([-self.w / 2, self.w / 2, -self.h / 2, self.h / 2])  # the paper arena, rps frame
        make = getattr(_barriers, "create_single_integrator_barrier_certificate_with_boundary", None) \
            or _barriers.create_si_barrier_certificate_with_boundary  # PyPI rps / current Robotarium
        self.barrier = make(barrier_gain=float(rb["barrier_gain"]), safety_radius=float(rb["safety_radius"]),
                            magnitude_limit=float(rb["magnitude_limit"]), boundary_points=walls)
        # the current Robotarium's mapping has no angular limit: it is applied below, as PyPI rps does
        self.si_to_uni, self.uni_to_si = create_si_to_uni_mapping(projection_distance=float(rb["projection_distance"]))
        self.x = None  # poses read since the last step
        self.strict, self.min_dist, self.min_margin = 0, math.inf, math.inf

    def poses(self):
        """This iteration's poses (3 x N, rps frame), read from the Robotarium once per step."""
        if self.x is None:
            self.x = np.array(self.r.get_poses(), dtype=float)  # a copy: PyPI rps hands out its own array
            c = self.x[:2].T
            d = np.sqrt(((c[:, None, :] - c[None, :, :]) ** 2).sum(-1))[np.triu_indices(self.n, 1)]
            self.min_dist = min(self.min_dist, float(d.min()) if d.size else math.inf)
            p = c + self.offset
            self.min_margin = min(self.min_margin, float(np.min([p[:, 0], self.w - p[:, 0], p[:, 1], self.h - p[:, 1]])))
        return self.x

    def si(self):
        """The single-integrator points (2 x N, rps frame) of this iteration's poses."""
        return self.uni_to_si(self.poses())

    def iterate(self, dxi):
        """One iteration with the desired single-integrator velocities dxi (2 x N, rps frame)."""
        x, rb = self.poses(), self.rb
        dxi = np.asarray(self.barrier(np.array(dxi, dtype=float), self.uni_to_si(x)), dtype=float).reshape(2, self.n)
        dxu = self.si_to_uni(dxi, x)
        lim = float(rb["angular_velocity_limit"])
        dxu[1] = np.clip(dxu[1], -lim, lim)
        R, Lb = float(rb["wheel_radius"]), float(rb["base_length"])
        wheels = np.abs(np.vstack([2 * dxu[0] - Lb * dxu[1], 2 * dxu[0] + Lb * dxu[1]]) / (2 * R)).max(axis=0)
        s = np.where(wheels > 0, np.minimum(1.0, float(rb["max_wheel_velocity"]) / np.where(wheels > 0, wheels, 1.0)), 1.0)
        dxu = dxu * s
        ahead = x[:2] + STRICT_OFFSET * np.vstack([np.cos(x[2]), np.sin(x[2])])  # as the Robotarium validates
        d2 = ((ahead[:, :, None] - ahead[:, None, :]) ** 2).sum(0)[np.triu_indices(self.n, 1)]
        self.strict += int(np.any(d2 <= STRICT_DIAMETER ** 2))
        self.r.set_velocities(np.arange(self.n), dxu)
        self.r.step()
        self.x = None


def waypoints(sw, targets, rb):
    """Drives every single-integrator point to `targets` (2 x N, rps frame): (iterations, arrived)."""
    ctrl = create_si_position_controller(x_velocity_gain=float(rb["waypoint_gain"]), y_velocity_gain=float(rb["waypoint_gain"]),
                                         velocity_magnitude_limit=float(rb["waypoint_speed"]))
    n = 0
    while True:
        si = sw.si()  # the check reads the poses the next step (here or in the episode) will use
        if np.all(np.linalg.norm(si - targets, axis=0) <= float(rb["arrival_error"])):
            return n, True
        if n >= int(rb["waypoint_iterations"]):
            return n, False
        sw.iterate(ctrl(si, targets))
        n += 1


def herd(sw, ex, horizon):
    """`horizon` model steps; the final points (N x 2, paper frame), success and chi."""
    h, rb = ex["herding"], ex["robot"]
    steps = int(rb["iterations_per_step"])
    step_time = steps * float(rb["dt"])
    for _ in range(horizon):
        P = sw.si().T + sw.offset
        dxi = desired_velocities(P, ex, step_time)
        for _ in range(steps):
            sw.iterate(dxi)
    P = sw.si().T + sw.offset
    F = P[int(h["leaders"]):]
    d2 = ((F - np.asarray(h["anchor"], float)) ** 2).sum(axis=1)
    inside = d2 <= float(h["herd_radius"]) ** 2
    return P, bool(inside.all()), float(inside.mean())


def _error_counts(errors):
    out = {}
    for name, keys in ERROR_KEYS.items():
        out[name] = int(sum(errors.get(k, 0) for k in keys))
    return out


def _end(r):
    """call_at_scripts_end (PyPI rps) or debug (the current Robotarium)."""
    (getattr(r, "call_at_scripts_end", None) or r.debug)()


def run_episode(ex, start, horizon, headless):
    """One Robotarium, the waypoint phase to `start`, one episode: the result as a dict."""
    if robotarium is None:
        raise UsageError(f"the Robotarium package rps is not installed ({_RPS_MISSING})")
    h = ex["herding"]
    N = int(h["leaders"]) + int(h["followers"])
    kw = {"number_of_robots": N, "show_figure": not headless, "sim_in_real_time": not headless}
    if headless:  # staging poses; on the testbed the Robotarium places the robots itself
        stage = np.array(ex["staging"], dtype=float).T
        stage[:2] -= np.array([[h["width"] / 2], [h["height"] / 2]])
        kw["initial_conditions"] = stage
    with contextlib.redirect_stdout(sys.stderr) if headless else contextlib.nullcontext():
        r = robotarium.Robotarium(**kw)
    # PyPI rps counts errors in a dict shared by every Robotarium of the process: difference it
    shared = (getattr(getattr(r, "_validate", None), "__defaults__", None) or (None,))[0]
    before = _error_counts(shared if isinstance(shared, dict) else {}) if headless else None
    sw = Swarm(r, ex)
    targets = np.vstack([np.array(start["leaders"], float), np.array(start["followers"], float)]).T - sw.offset[:, None]
    n, arrived = waypoints(sw, targets, ex["robot"])
    P, success, chi = herd(sw, ex, horizon)
    L = int(h["leaders"])
    res = {"leaders": P[:L].tolist(), "followers": P[L:].tolist(), "success": success, "chi": chi,
           "waypoint_iterations": n, "arrived": arrived}
    if headless:
        after = _error_counts(getattr(r, "_errors", {}) or {})
        res["errors"] = {k: after[k] - before[k] for k in after}
    res.update({"strict_collisions": sw.strict, "min_centre_distance": sw.min_dist, "min_wall_margin": sw.min_margin})
    with contextlib.redirect_stdout(sys.stderr) if headless else contextlib.nullcontext():
        _end(r)
    return res


# ---------------------------------------------------------------- the command line

def _load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except OSError as e:
        raise UsageError(f"cannot read {path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise UsageError(f"{path} is not valid JSON: {e}") from None


def _parse(argv):
    opts = {}
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in ("-h", "--help"):
            print(__doc__.strip())
            sys.exit(0)
        if a not in ("--starts", "--horizon", "--forward"):
            raise UsageError(f"unknown argument {a!r} (expected --starts FILE, --horizon T, --forward FILE)")
        if i + 1 >= len(argv):
            raise UsageError(f"{a} needs a value")
        opts[a[2:]] = argv[i + 1]
        i += 2
    if "horizon" in opts:
        try:
            opts["horizon"] = int(opts["horizon"])
        except ValueError:
            opts["horizon"] = 0
        if opts["horizon"] < 1:
            raise UsageError(f"--horizon must be a positive integer, got {argv[argv.index('--horizon') + 1]!r}")
    return opts


def _forward(ex, path):
    states = _load_json(path)
    if not isinstance(states, list):
        raise UsageError(f"{path} must hold a JSON list of states")
    for i, s in enumerate(states):
        check_start(s, ex, f"{path}: state {i}")
        k = s.get("leader")
        if not (isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(s["leaders"])):
            raise UsageError(f"{path}: state {i} has leader {k!r}, expected an index below {len(s['leaders'])}")
    for s in states:
        q = q_values(np.array(s["leaders"], float), np.array(s["followers"], float), s["leader"], ex)
        print(json.dumps({"q": [float(v) for v in q]}), flush=True)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        opts = _parse(argv)
        ex = check_export(EXPORT)
        horizon = opts.get("horizon", int(ex["herding"]["horizon"]))
        if "forward" in opts:
            _forward(ex, opts["forward"])
        elif "starts" in opts:
            starts = _load_json(opts["starts"])
            if not isinstance(starts, list):
                raise UsageError(f"{opts['starts']} must hold a JSON list of starts")
            for i, s in enumerate(starts):
                check_start(s, ex, f"{opts['starts']}: start {i}")
            for i, s in enumerate(starts):
                res = run_episode(ex, s, horizon, headless=True)
                print(json.dumps({"episode": i, **res}), flush=True)
        else:  # the experiment
            res = run_episode(ex, ex["start"], horizon, headless=False)
            print(f"herding: success {res['success']}, chi {res['chi']:.2f}, waypoint iterations "
                  f"{res['waypoint_iterations']} (arrived {res['arrived']})")
    except UsageError as e:
        print(f"main.py: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
