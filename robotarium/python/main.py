"""A learned herding leader on the Robotarium (written out by `swarm export robotarium`).

The leaders take the heading of the largest Q value of the exported network: a set network
("sets") sees the whole state (agents::policy::Greedy); a team network ("team") is run
decentralised, each leader on its own view, the followers and other leaders within delta of it
(agents::policy::{Decentralised, TeamGreedy}). The followers flee every leader within delta (eq. 7
of docs/model.md). A model step holds those velocities for `iterations_per_step` iterations, each
through the rps barrier certificate (the paper arena's walls), the single-integrator to unicycle
mapping and a wheel-speed limit. Paper frame: [0, width] x [0, height]; rps frame: the paper
frame minus (width/2, height/2). Positions are single-integrator points; leaders come first.

    python3 main.py                                  the experiment (figure, real time, EXPORT["start"])
    python3 main.py --starts FILE.json [--horizon T] headless, one JSON line per start
    python3 main.py --forward FILE.json              the Q values of each state, one JSON line each
    ... --leader drive|one-step                      the leaders on a hand-made baseline instead of the network

--leader picks the leaders' policy: "network" (the default), or one of the swarm's baselines on
the whole state (agents::policy::{Drive, OneStep}): "drive" heads for a point delta - 0.05 m
behind the followers' centre, on the far side from the anchor, then towards the anchor;
"one-step" (the swarm's "greedy") takes the heading of the lowest mean cost two ticks on in the
known model, the other leaders standing still. With a baseline, --forward prints each state's
heading ({"heading": k}) instead of Q values.

--forward prints, for each state {"leaders", "followers", "leader"}, the eight Q values of that
leader in the world's heading order (SetNet / TeamNet::heading_values). For a team network they
come from the leader's view alone; a leader that sees no follower (and no leader) gets the
network's values of its empty view, which is also what it acts on: TeamGreedy has no fallback.
"""
import contextlib
import json
import math
import sys

try:
    import numpy as np
except ImportError:
    print("main.py: numpy is not installed (pip install numpy)", file=sys.stderr)
    sys.exit(2)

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
TEAM_FOLLOWER_FEATURES = 7  # agents/src/nets/team_views.rs
TEAM_LEADER_FEATURES = 6
TEAM_GLOBAL_FEATURES = 11
STRICT_OFFSET = 0.025  # the current Robotarium's collider: this far ahead of the centre,
STRICT_DIAMETER = 0.135  # this wide
STILL = 1e-4  # m per iteration: a point moving less stands still (the waypoint phase's end)
ERROR_KEYS = {"boundary": ("boundary", "robots_outside_boundaries"),  # (PyPI rps, current Robotarium)
              "collision": ("collision", "robots_too_close"), "actuator": ("actuator", "exceeded_actuator_limits")}
_NETS = {}  # id(export) -> (export, SetNet or TeamNet)


class UsageError(Exception):
    """A problem with the input: reported on one line, exit code 2."""


# ---------------------------------------------------------------- the export

HERDING_FLOATS = ("width", "height", "dt", "delta", "leader_speed", "follower_speed_cap", "herd_radius")
ROBOT_FLOATS = ("dt", "projection_distance", "barrier_gain", "safety_radius", "magnitude_limit", "waypoint_gain",
                "waypoint_speed", "arrival_error", "max_wheel_velocity", "wheel_radius", "base_length",
                "angular_velocity_limit")


def check_export(ex):
    """The export with its numbers as float and int; UsageError unless it is usable."""
    if ex is None:
        raise UsageError("this main.py has no EXPORT: write it with `swarm export robotarium`")
    try:
        net, h0, r0 = ex["network"], ex["herding"], ex["robot"]
        if net.get("kind") not in NETWORKS:
            raise UsageError(f"network kind {net.get('kind')!r} is not supported: this script runs \"sets\" and \"team\"")
        h = {k: float(h0[k]) for k in HERDING_FLOATS}
        h.update({k: int(h0[k]) for k in ("leaders", "followers", "horizon")}, anchor=[float(v) for v in h0["anchor"]])
        rb = {k: float(r0[k]) for k in ROBOT_FLOATS}
        rb.update({k: int(r0[k]) for k in ("iterations_per_step", "waypoint_iterations")})
        L, F = h["leaders"], h["followers"]
        if min(L, F, h["horizon"], rb["iterations_per_step"]) < 1 or len(h["anchor"]) != 2:
            raise UsageError("the export needs leaders, followers, horizon and iterations_per_step >= 1 and an anchor [x, y]")
        e, hid = int(net["embed"]), int(net["hidden"])
        want = NETWORKS[net["kind"]].param_count(e, hid)
        if len(net["params"]) != want or not np.isfinite(np.asarray(net["params"], dtype=float)).all():
            raise UsageError(f"the network has {len(net['params'])} parameters, expected {want} finite ones for embed {e}, hidden {hid}")
        stage = np.asarray(ex["staging"], dtype=float)
        if stage.shape != (L + F, 3) or not np.isfinite(stage).all():
            raise UsageError(f"the export's staging must hold {L + F} poses [x, y, theta] of finite numbers")
        out = dict(ex, herding=h, robot=rb)
        check_start(ex["start"], out, "the export's start")
    except (KeyError, TypeError, ValueError) as e:
        raise UsageError(f"the export is malformed: {type(e).__name__} {e}") from None
    return out


def check_start(s, ex, name):
    """Raises UsageError unless `s` holds the export's numbers of leaders and followers."""
    h = ex["herding"]
    if not isinstance(s, dict):
        raise UsageError(f"{name} is not an object with \"leaders\" and \"followers\"")
    for key, n in (("leaders", h["leaders"]), ("followers", h["followers"])):
        pts = s.get(key)
        if not isinstance(pts, list) or len(pts) != n:
            raise UsageError(f"{name} has {len(pts) if isinstance(pts, list) else 'no'} {key}, the export has {n}")
        for p in pts:
            if not (isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in p)):
                raise UsageError(f"{name}: {key} entry {p!r} is not a point [x, y] of finite numbers")


# ---------------------------------------------------------------- the network

def pool(rows, w, b):
    """sets.rs: the shared ReLU layer of each row, pooled by mean and max (0 for no rows; the
    embeddings are >= 0: a max from 0 is the max)."""
    if not len(rows):
        return np.zeros(2 * len(b))
    z = np.maximum(rows @ w + b, 0.0)
    return np.concatenate([z.mean(axis=0), z.max(axis=0)])


class SetNet:
    """agents::nets::SetNet in float64: W_e, b_e, W_h, b_h, W_o, b_o, row-major, inputs along rows."""

    @staticmethod
    def param_count(e, h):  # SetNet::param_count
        return (FOLLOWER_FEATURES + 1) * e + (2 * e + GLOBAL_FEATURES + 1) * h + (h + 1) * HEADINGS

    def __init__(self, net):
        e, h = int(net["embed"]), int(net["hidden"])
        p = np.asarray(net["params"], dtype=np.float64)
        cuts = np.cumsum([FOLLOWER_FEATURES * e, e, (2 * e + GLOBAL_FEATURES) * h, h, h * HEADINGS, HEADINGS])
        we, be, wh, bh, wo, bo = np.split(p, cuts[:-1])
        self.we, self.be = we.reshape(FOLLOWER_FEATURES, e), be
        self.wh, self.bh = wh.reshape(2 * e + GLOBAL_FEATURES, h), bh
        self.wo, self.bo = wo.reshape(h, HEADINGS), bo

    def forward(self, rows, glob):
        """The eight outputs (mirrored frame) of one view: followers' rows (F x 8), globals (9)."""
        pooled = np.concatenate([pool(rows, self.we, self.be), glob])  # the shared ReLU embedding, pooled
        hid = np.maximum(pooled @ self.wh + self.bh, 0.0)
        return hid @ self.wo + self.bo


class TeamNet:
    """agents::nets::TeamNet in float64: W_f, b_f, W_l, b_l, W_h, b_h, W_o, b_o, row-major, inputs
    along rows. The visible followers and the other visible leaders are each a set (a ReLU layer
    per kind, pooled by mean and max); then the head (head.rs) on [mean_f, max_f, mean_l, max_l,
    the 11 globals]: a ReLU layer of `hidden` units and eight outputs (mirrored frame)."""

    @staticmethod
    def param_count(e, h):  # TeamNet::param_count
        return (TEAM_FOLLOWER_FEATURES + TEAM_LEADER_FEATURES + 2) * e + (4 * e + TEAM_GLOBAL_FEATURES + 1) * h \
            + (h + 1) * HEADINGS

    def __init__(self, net):
        e, h = int(net["embed"]), int(net["hidden"])
        p = np.asarray(net["params"], dtype=np.float64)
        sizes = [TEAM_FOLLOWER_FEATURES * e, e, TEAM_LEADER_FEATURES * e, e, (4 * e + TEAM_GLOBAL_FEATURES) * h, h,
                 h * HEADINGS, HEADINGS]
        wf, bf, wl, bl, wh, bh, wo, bo = np.split(p, np.cumsum(sizes)[:-1])
        self.wf, self.bf = wf.reshape(TEAM_FOLLOWER_FEATURES, e), bf
        self.wl, self.bl = wl.reshape(TEAM_LEADER_FEATURES, e), bl
        self.wh, self.bh = wh.reshape(4 * e + TEAM_GLOBAL_FEATURES, h), bh
        self.wo, self.bo = wo.reshape(h, HEADINGS), bo

    def forward(self, frows, lrows, glob):
        """The eight outputs (mirrored frame) of one view: follower rows (n x 7), leader rows
        (m x 6), globals (11); either set may be empty."""
        pooled = np.concatenate([pool(frows, self.wf, self.bf), pool(lrows, self.wl, self.bl), glob])
        hid = np.maximum(pooled @ self.wh + self.bh, 0.0)
        return hid @ self.wo + self.bo


NETWORKS = {"sets": SetNet, "team": TeamNet}


def frame_flips(h):
    """agents::model::Frame::of: mirror x (y) when the anchor lies right of (above) the middle."""
    return h["anchor"][0] > 0.5 * h["width"], h["anchor"][1] > 0.5 * h["height"]


def mirror(q, flips, h):
    """Frame::point: a point in the mirrored frame (its own inverse)."""
    return np.array([h["width"] - q[0] if flips[0] else q[0], h["height"] - q[1] if flips[1] else q[1]])


def mirror_heading(k, flips):
    """Frame::heading: heading k in the other frame (its own inverse): phi -> pi - phi, -phi."""
    k = (HEADINGS + 4 - k) % HEADINGS if flips[0] else k % HEADINGS
    return (HEADINGS - k) % HEADINGS if flips[1] else k


def encode(leader, followers, h):
    """set_views::encode: the followers' rows and the globals of one leader, mirrored frame."""
    flips = frame_flips(h)
    a, l = mirror(h["anchor"], flips, h), mirror(leader, flips, h)
    rows = np.zeros((len(followers), FOLLOWER_FEATURES))
    for j, f in enumerate(followers):
        f = mirror(f, flips, h)
        d, g = f - l, f - a
        dn, gn = math.sqrt(d[0] * d[0] + d[1] * d[1]), math.sqrt(g[0] * g[0] + g[1] * g[1])  # as model::norm
        # within delta of the leader, outside the success radius
        rows[j] = [d[0], d[1], dn, g[0], g[1], gn, float(dn <= h["delta"]), float(gn > h["herd_radius"])]
    la = l - a
    lan = math.sqrt(la[0] * la[0] + la[1] * la[1])
    glob = np.array([la[0], la[1], lan, l[0], h["width"] - l[0], l[1], h["height"] - l[1], a[0], a[1]])
    return rows, glob


def within_delta(l, r, h):
    """model::within_delta: |r - l|^2 <= delta^2 (the rule of eq. 7)."""
    d = r - l
    return d[0] * d[0] + d[1] * d[1] <= h["delta"] * h["delta"]


def leader_view(leaders, followers, i, h):
    """model::leader_view, world frame: leader i, the other leaders and the followers within delta
    of it, each in their order in the state."""
    me = leaders[i]
    others = [o for j, o in enumerate(leaders) if j != i and within_delta(me, o, h)]
    return me, others, [f for f in followers if within_delta(me, f, h)]


def encode_team(me, others, followers, h):
    """team_views::encode_view: the follower rows, leader rows and globals of one view, mirrored frame."""
    flips = frame_flips(h)
    a, l = mirror(h["anchor"], flips, h), mirror(me, flips, h)
    norm = lambda v: math.sqrt(v[0] * v[0] + v[1] * v[1])  # as model::norm
    frows, lrows = np.zeros((len(followers), TEAM_FOLLOWER_FEATURES)), np.zeros((len(others), TEAM_LEADER_FEATURES))
    for j, f in enumerate(followers):
        f = mirror(f, flips, h)
        d, g = f - l, f - a
        gn = norm(g)
        frows[j] = [d[0], d[1], norm(d), g[0], g[1], gn, float(gn > h["herd_radius"])]  # outside the success radius
    for j, o in enumerate(others):
        o = mirror(o, flips, h)
        d, g = o - l, o - a
        lrows[j] = [d[0], d[1], norm(d), g[0], g[1], norm(g)]
    la = l - a  # then a tenth of the followers seen, half the other leaders seen
    glob = np.array([la[0], la[1], norm(la), l[0], h["width"] - l[0], l[1], h["height"] - l[1], a[0], a[1],
                     0.1 * len(followers), 0.5 * len(others)])
    return frows, lrows, glob


def q_values(P_leaders, P_followers, leader_index, export=None):
    """Q of each heading of leader `leader_index` (world heading order, as heading_values). "sets":
    the whole state is seen, the other leaders are not part of the input; "team": only the
    leader's view (within delta), possibly empty."""
    ex = EXPORT if export is None else export
    if id(ex) not in _NETS:  # the export is kept alive with its net: ids stay unique
        _NETS[id(ex)] = (ex, NETWORKS[ex["network"]["kind"]](ex["network"]))
    h, net = ex["herding"], _NETS[id(ex)][1]
    leaders, followers = np.asarray(P_leaders, float).reshape(-1, 2), np.asarray(P_followers, float).reshape(-1, 2)
    if ex["network"]["kind"] == "team":
        q = net.forward(*encode_team(*leader_view(leaders, followers, leader_index, h), h))
    else:
        q = net.forward(*encode(leaders[leader_index], followers, h))
    flips = frame_flips(h)
    return np.array([q[mirror_heading(k, flips)] for k in range(HEADINGS)])


def argmax(q):
    """model::argmax: the index of the largest value, ties to the lowest index (the first maximum)."""
    best = 0
    for k in range(1, len(q)):
        if q[k] > q[best]:
            best = k
    return best


# ---------------------------------------------------------------- the baselines

def heading_towards(d):
    """baselines::heading_towards: the heading of the largest dot product with d (the first)."""
    return argmax([DIRS[k][0] * d[0] + DIRS[k][1] * d[1] for k in range(HEADINGS)])


def drive_heading(leaders, followers, i, h):
    """agents::policy::Drive: the point delta - 0.05 m behind the followers' centre of mass, on the
    far side from the anchor; within two steps of it, towards the anchor."""
    n, c = float(len(followers)), [0.0, 0.0]
    for f in followers:  # the order and rounding of the Rust fold
        c = [c[0] + f[0] / n, c[1] + f[1] / n]
    a, offset = h["anchor"], h["delta"] - 0.05
    away = [c[0] - a[0], c[1] - a[1]]
    norm = max(math.sqrt(away[0] * away[0] + away[1] * away[1]), 1e-12)
    target = [c[0] + offset * away[0] / norm, c[1] + offset * away[1] / norm]
    l = leaders[i]
    to_target = [target[0] - l[0], target[1] - l[1]]
    if math.sqrt(to_target[0] ** 2 + to_target[1] ** 2) <= 2.0 * h["leader_speed"] * h["dt"]:
        return heading_towards([-away[0], -away[1]])
    return heading_towards(to_target)


def advance(q, v, h):
    """model::advance: one tick under the wall rule (a component that would cross a wall is zeroed)."""
    out = [v[0], v[1]]
    for ax, limit in ((0, h["width"]), (1, h["height"])):
        nxt = q[ax] + v[ax] * h["dt"]
        if nxt < 0.0 or nxt > limit:
            out[ax] = 0.0
    return [q[0] + out[0] * h["dt"], q[1] + out[1] * h["dt"]]


def one_step_heading(leaders, followers, i, h):
    """agents::policy::OneStep: the heading whose mean cost J two ticks on (followers answer a
    tick late) is lowest, the other leaders standing still; ties to the first."""
    lead = [list(map(float, l)) for l in leaders]
    after = lambda fs, ls: [advance(f, follower_step(np.array(f), np.array(ls), h), h) for f in fs]
    f1 = after([list(map(float, f)) for f in followers], lead)
    a, j = h["anchor"], []
    for k in range(HEADINGS):
        ls = [l[:] for l in lead]
        ls[i] = advance(lead[i], [h["leader_speed"] * DIRS[k][0], h["leader_speed"] * DIRS[k][1]], h)
        cost = 0.0
        for f in after(f1, ls):
            d = [f[0] - a[0], f[1] - a[1]]
            cost += d[0] * d[0] + d[1] * d[1]
        j.append(cost / len(followers))
    return argmax([-v for v in j])  # model::argmin: the first of the lowest


BASELINES = {"drive": drive_heading, "one-step": one_step_heading}


def heading(leaders, followers, i, ex, leader_policy):
    """The heading leader i takes: the network's largest Q value, or the baseline's."""
    if leader_policy == "network":
        return argmax(q_values(leaders, followers, i, ex))
    return BASELINES[leader_policy](leaders, followers, i, ex["herding"])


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
    cap, n2 = h["follower_speed_cap"], v[0] * v[0] + v[1] * v[1]  # model::cap_speed
    return v * (cap / math.sqrt(n2)) if n2 > cap * cap else v


def desired_velocities(P, ex, step_time, leader_policy="network"):
    """2 x N velocities (m/s) of one model step from the paper-frame points P (N x 2)."""
    h, L = ex["herding"], ex["herding"]["leaders"]
    leaders, dxi = P[:L], np.zeros((2, len(P)))
    for i in range(L):  # every leader on the same state; a team leader on its view, empty or not
        k = heading(leaders, P[L:], i, ex, leader_policy)  # (TeamGreedy: no fallback for an empty view)
        dxi[:, i] = h["leader_speed"] * h["dt"] * DIRS[k] / step_time  # a model step's displacement
    for j in range(L, len(P)):
        dxi[:, j] = follower_step(P[j], leaders, h) * h["dt"] / step_time
    return dxi


# ---------------------------------------------------------------- the robots

class Swarm:
    """A Robotarium and the per-iteration pipeline: barrier, unicycle mapping, wheel limit. get_poses
    is called once before each step: the poses read are kept until the step, so the arrival check
    and the first herding step share one read."""

    def __init__(self, r, ex):
        rb, h = ex["robot"], ex["herding"]
        self.r, self.rb, self.n = r, rb, h["leaders"] + h["followers"]
        self.w, self.h = h["width"], h["height"]
        self.offset = np.array([self.w / 2, self.h / 2])
        walls = np.array([-self.w / 2, self.w / 2, -self.h / 2, self.h / 2])  # the paper arena, rps frame
        make = getattr(_barriers, "create_single_integrator_barrier_certificate_with_boundary", None) \
            or _barriers.create_si_barrier_certificate_with_boundary  # PyPI rps / current Robotarium
        self.barrier = make(barrier_gain=rb["barrier_gain"], safety_radius=rb["safety_radius"],
                            magnitude_limit=rb["magnitude_limit"], boundary_points=walls)
        # the current Robotarium's mapping has no angular limit: it is applied below, as PyPI rps does
        self.si_to_uni, self.uni_to_si = create_si_to_uni_mapping(projection_distance=rb["projection_distance"])
        self.x = None  # poses read since the last step
        self.strict, self.min_dist, self.min_margin = 0, math.inf, math.inf

    def poses(self):
        """This iteration's poses (3 x N, rps frame), read from the Robotarium once per step."""
        if self.x is None:
            self.x = np.array(self.r.get_poses(), dtype=float)  # a copy: PyPI rps hands out its own array
            c = self.x[:2].T
            d = np.sqrt(((c[:, None, :] - c[None, :, :]) ** 2).sum(-1))[np.triu_indices(self.n, 1)]
            self.min_dist = min(self.min_dist, float(d.min()))  # N >= 2
            p = c + self.offset
            self.min_margin = min(self.min_margin, float(np.min([p[:, 0], self.w - p[:, 0], p[:, 1], self.h - p[:, 1]])))
        return self.x

    def si(self):
        """The single-integrator points (2 x N, rps frame) of this iteration's poses."""
        return self.uni_to_si(self.poses())

    def iterate(self, dxi):
        """One iteration with the desired single-integrator velocities dxi (2 x N, rps frame)."""
        x, rb = self.poses(), self.rb
        try:
            dxi = np.asarray(self.barrier(np.array(dxi, dtype=float), self.uni_to_si(x)), dtype=float).reshape(2, self.n)
        except (ValueError, ArithmeticError):  # PyPI rps's QP failed: hold still, as the current
            dxi = np.zeros((2, self.n))  # Robotarium's certificate and the Rust world do
        dxu = self.si_to_uni(dxi, x)
        dxu[1] = np.clip(dxu[1], -rb["angular_velocity_limit"], rb["angular_velocity_limit"])
        R, Lb, wmax = rb["wheel_radius"], rb["base_length"], rb["max_wheel_velocity"]
        wheels = np.abs(np.vstack([2 * dxu[0] - Lb * dxu[1], 2 * dxu[0] + Lb * dxu[1]]) / (2 * R)).max(axis=0)
        # s = min(1, wmax / max wheel); 1e-12 under it where it binds, or rounding can leave a
        # wheel 2e-15 over the limit and the Robotarium counts an actuator error
        s = np.where(wheels > wmax, wmax / np.where(wheels > wmax, wheels, 1.0) * (1.0 - 1e-12), 1.0)
        ahead = x[:2] + STRICT_OFFSET * np.vstack([np.cos(x[2]), np.sin(x[2])])  # as the Robotarium validates
        d2 = ((ahead[:, :, None] - ahead[:, None, :]) ** 2).sum(0)[np.triu_indices(self.n, 1)]
        self.strict += int(np.any(d2 <= STRICT_DIAMETER ** 2))
        self.r.set_velocities(np.arange(self.n), dxu * s)
        self.r.step()
        self.x = None


def waypoints(sw, targets, rb):
    """Drives every single-integrator point to `targets` (2 x N, rps frame): (iterations, arrived)."""
    ctrl = create_si_position_controller(x_velocity_gain=rb["waypoint_gain"], y_velocity_gain=rb["waypoint_gain"],
                                         velocity_magnitude_limit=rb["waypoint_speed"])
    n = 0
    while True:
        si = sw.si()  # the check reads the poses the next step (here or in the episode) will use
        there = ((si - targets) ** 2).sum(axis=0) <= rb["arrival_error"] ** 2
        if np.all(there):
            return n, True
        if n >= rb["waypoint_iterations"]:
            return n, False
        sw.iterate(ctrl(si, targets))
        n += 1
        # the robots not there are held by the certificate (none moved 0.1 mm): the phase is over
        moved = np.sqrt(((sw.si() - si) ** 2).sum(axis=0))
        if np.all(there | (moved < STILL)):
            return n, False


def herd(sw, ex, horizon, leader_policy="network"):
    """`horizon` model steps; the final points (N x 2, paper frame), success and chi."""
    h, steps = ex["herding"], ex["robot"]["iterations_per_step"]
    step_time = steps * ex["robot"]["dt"]
    for _ in range(horizon):
        P = sw.si().T + sw.offset
        dxi = desired_velocities(P, ex, step_time, leader_policy)
        for _ in range(steps):
            sw.iterate(dxi)
    P = sw.si().T + sw.offset
    inside = ((P[h["leaders"]:] - np.array(h["anchor"])) ** 2).sum(axis=1) <= h["herd_radius"] ** 2
    return P, bool(inside.all()), float(inside.mean())


def _error_counts(errors):
    return {name: int(sum(errors.get(k, 0) for k in keys)) for name, keys in ERROR_KEYS.items()}


def run_episode(ex, start, horizon, headless, leader_policy="network"):
    """One Robotarium, the waypoint phase to `start`, one episode: the result as a dict."""
    if robotarium is None:
        raise UsageError(f"the Robotarium package rps is not installed ({_RPS_MISSING})")
    h, L = ex["herding"], ex["herding"]["leaders"]
    kw = {"number_of_robots": L + h["followers"], "show_figure": not headless, "sim_in_real_time": not headless}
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
    P, success, chi = herd(sw, ex, horizon, leader_policy)
    res = {"leaders": P[:L].tolist(), "followers": P[L:].tolist(), "success": success, "chi": chi,
           "waypoint_iterations": n, "arrived": arrived}
    if headless:
        after = _error_counts(getattr(r, "_errors", {}) or {})
        res["errors"] = {k: after[k] - before[k] for k in after}
    res.update({"strict_collisions": sw.strict, "min_centre_distance": sw.min_dist, "min_wall_margin": sw.min_margin})
    with contextlib.redirect_stdout(sys.stderr) if headless else contextlib.nullcontext():
        (getattr(r, "call_at_scripts_end", None) or r.debug)()  # PyPI rps / the current Robotarium
    return res


# ---------------------------------------------------------------- the command line

def _load_list(path, what):
    """The JSON list in the file `path`; UsageError when it cannot be read or is not a list."""
    try:
        with open(path) as f:
            v = json.load(f)
    except OSError as e:
        raise UsageError(f"cannot read {path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise UsageError(f"{path} is not valid JSON: {e}") from None
    if not isinstance(v, list):
        raise UsageError(f"{path} must hold a JSON list of {what}")
    return v


def _parse(argv):
    opts, i = {}, 0
    while i < len(argv):
        a = argv[i]
        if a in ("-h", "--help"):
            print(__doc__.strip())
            sys.exit(0)
        if a not in ("--starts", "--horizon", "--forward", "--leader"):
            raise UsageError(f"unknown argument {a!r} (expected --starts FILE, --horizon T, --forward FILE, --leader POLICY)")
        if i + 1 >= len(argv):
            raise UsageError(f"{a} needs a value")
        opts[a[2:]] = argv[i + 1]
        i += 2
    if "horizon" in opts:
        t = opts["horizon"]
        if not (t.isdigit() and int(t) > 0):
            raise UsageError(f"--horizon must be a positive integer, got {t!r}")
        opts["horizon"] = int(t)
    leader = opts.setdefault("leader", "network")
    if leader != "network" and leader not in BASELINES:
        raise UsageError(f"--leader must be network, {', '.join(BASELINES)}; got {leader!r}")
    return opts


def _forward(ex, path, leader):
    states = _load_list(path, "states")
    for i, s in enumerate(states):
        check_start(s, ex, f"{path}: state {i}")
        k = s.get("leader")
        if not (isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(s["leaders"])):
            raise UsageError(f"{path}: state {i} has leader {k!r}, expected an index below {len(s['leaders'])}")
    for s in states:
        leaders, followers = np.array(s["leaders"], float), np.array(s["followers"], float)
        if leader == "network":
            q = q_values(leaders, followers, s["leader"], ex)
            print(json.dumps({"q": [float(v) for v in q]}), flush=True)
        else:
            print(json.dumps({"heading": heading(leaders, followers, s["leader"], ex, leader)}), flush=True)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        opts = _parse(argv)
        ex = check_export(EXPORT)
        horizon, leader = opts.get("horizon", ex["herding"]["horizon"]), opts["leader"]
        if "forward" in opts:
            _forward(ex, opts["forward"], leader)
        elif "starts" in opts:
            starts = _load_list(opts["starts"], "starts")
            for i, s in enumerate(starts):
                check_start(s, ex, f"{opts['starts']}: start {i}")
            for i, s in enumerate(starts):
                res = run_episode(ex, s, horizon, True, leader)
                print(json.dumps({"episode": i, **res}), flush=True)
        else:  # the experiment
            res = run_episode(ex, ex["start"], horizon, False, leader)
            print(f"herding: success {res['success']}, chi {res['chi']:.2f}, waypoint iterations "
                  f"{res['waypoint_iterations']} (arrived {res['arrived']})")
    except UsageError as e:
        print(f"main.py: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
