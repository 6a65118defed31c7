"""meshcat playback of learning runs, without a server unless asked for.

A :class:`RecordingWindow` stands in for meshcat's ZMQ connection: every command a
``meshcat.Visualizer`` sends is kept in a scene tree in this process, exactly as meshcat's
server keeps it, so that the scene can be written as meshcat's self-contained static HTML
(no server, no network) or handed to a loopback-only live server (:mod:`exo_ilc.viz.server`).

:func:`build_playback` draws the arm (its URDF visual geometry, through Pinocchio's
``MeshcatVisualizer``), a translucent ghost arm following q_d(t), the hand path of the
reference and of each iteration, and a label naming the iteration playing; the chosen
iterations play one after another as one meshcat animation at real-time speed (scrubbable
with meshcat's animation controls).
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation
from meshcat.servers.tree import SceneTree, find_node, walk
from pinocchio.visualize import MeshcatVisualizer

from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import TRAJECTORIES

__all__ = [
    "RecordingWindow",
    "PlaybackData",
    "build_playback",
    "Playback",
    "HAND_FRAME",
    "hand_frame",
]

#: The URDF frame whose path is drawn.
HAND_FRAME = "fingertip"


def hand_frame(model) -> int | None:
    """The frame whose path is drawn: :data:`HAND_FRAME`, else the chain's last frame.

    Any URDF arm (a UR5's ``tool0``, a z1's gripper) has no ``fingertip``: the last frame
    attached to its last moving joint is then its hand.

    Parameters
    ----------
    model : pinocchio.Model

    Returns
    -------
    int or None
        The frame's index; None for a model without moving joints.
    """
    if model.existFrame(HAND_FRAME):
        return model.getFrameId(HAND_FRAME)
    last = model.njoints - 1
    ids = [i for i, f in enumerate(model.frames) if f.parentJoint == last and last > 0]
    return ids[-1] if ids else None


#: Where hidden objects wait (below the grid, out of view).
_HIDDEN = np.array([0.0, 0.0, -50.0])
_GHOST_RGBA = [0.55, 0.75, 0.55, 0.35]
_REF_PATH_COLOR = 0x2E9E3E
_PATH_COLORS = (0xD62728, 0x1F77B4, 0x9467BD, 0xFF7F0E, 0x8C564B, 0xE377C2)


class RecordingWindow:
    """In-process replacement of meshcat's ``ViewerWindow``: records the scene tree.

    Notes
    -----
    Mirrors what ``meshcat.servers.zmqserver.ZMQWebSocketBridge`` does with the commands it
    receives, so the tree can be served (:attr:`tree`) or exported (:meth:`static_html`).
    """

    def __init__(self):
        self.tree = SceneTree()
        self.web_url = None
        self.zmq_url = None

    def send(self, command) -> None:
        """Store one meshcat command (set_object, set_transform, ...).

        Parameters
        ----------
        command : object
            A meshcat command object.
        """
        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()
        else:
            raise ExoIlcInputError(f"meshcat command {kind!r} is not supported offline")

    def get_image(self):  # pragma: no cover - no browser behind a recording
        """Not available: a recorded scene has no browser (raises :class:`RuntimeError`)."""
        raise RuntimeError("a recorded scene has no browser to take an image from")

    def messages(self) -> list[bytes]:
        """The scene as the msgpack messages a browser receives, in tree order."""
        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                out.append(node.animation)
        return out

    def static_html(self, title: str = "exo-ilc playback", overlay: str = "") -> str:
        """meshcat's self-contained static HTML page (viewer JS inlined, no network).

        ``overlay`` is extra HTML/JS placed after the viewer (it may use ``viewer``).

        Parameters
        ----------
        title : str
            Page title.
        overlay : str
            Extra HTML/JS after the viewer.
        """
        js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
        commands = "\n".join(
            "fetch('data:application/octet-binary;base64,"
            + base64.b64encode(m).decode()
            + "').then(r => r.arrayBuffer())"
            + ".then(b => viewer.handle_command_bytearray(new Uint8Array(b)));"
            for m in self.messages()
        )
        return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
</script>
{overlay}
</body>
</html>
"""


@dataclass(frozen=True)
class PlaybackData:
    """Joint trajectories to play.

    Attributes
    ----------
    t : (N,) array
    q_ref : (N, n) array
    q : dict of int to (N, n) arrays
        Actual motion per iteration (1-based).
    urdf : Path
        The arm to draw.
    plant : str
    """

    t: np.ndarray
    q_ref: np.ndarray
    q: dict
    urdf: Path
    plant: str = "nonlinear"

    @classmethod
    def from_run_dir(cls, run_dir, plant: str | None = None, iterations=None) -> PlaybackData:
        """Read ``trajectories.npz`` written by ``exo-ilc paper``.

        Parameters
        ----------
        run_dir : path-like
        plant : str, optional
            A registered plant; default the first the run has in
            :data:`~exo_ilc.sim.plants.PLAYBACK_ORDER` (nonlinear first).
        iterations : iterable of int, optional
            Default: every kept iteration.
        """
        from exo_ilc.io import read_trajectories
        from exo_ilc.sim.plants import PLAYBACK_ORDER

        stored = read_trajectories(run_dir, PLAYBACK_ORDER)
        path = Path(run_dir) / TRAJECTORIES
        plants = list(stored.plants)
        plant = plant or plants[0]
        if plant not in stored.plants:
            raise ExoIlcInputError(f"{path}: no trajectories of plant {plant!r} (has {plants})")
        traj = stored.plants[plant]
        kept = [int(k) for k in traj.iterations]
        wanted = kept if iterations is None else [int(k) for k in iterations]
        missing = [k for k in wanted if k not in kept]
        if missing:
            raise ExoIlcInputError(
                f"{path}: iteration(s) {missing} of the {plant} plant were not kept "
                f"(kept: {kept}; choose them with run.keep_iterations)"
            )
        if traj.urdf is None:
            raise ExoIlcInputError(f"{path}: no URDF recorded for the {plant} plant")
        q = {k: traj.q[kept.index(k)] for k in wanted}
        return cls(stored.t, stored.q_ref, q, traj.urdf, plant)


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


@dataclass
class Playback:
    """A recorded playback scene.

    Attributes
    ----------
    window : RecordingWindow
    visualizer : meshcat.Visualizer
    duration : float
        Length of the animation (s of wall-clock time at the chosen speed).
    iterations : list of int
    segment : float
        Animation time (s) given to one iteration.
    plant : str
    trial_duration : float
        Length of one trial (s): the trial time of the last frame of a segment.
    fps : int
        Animation frames per second.
    """

    window: RecordingWindow
    visualizer: meshcat.Visualizer
    duration: float
    iterations: list
    segment: float = 0.0
    plant: str = ""
    trial_duration: float = 0.0
    fps: int = 30

    def overlay(self) -> str:
        """HTML/JS naming the iteration and trial time of the pose shown.

        The time is meshcat's ``viewer.animator.time``: the animation clock while playing,
        the scrubber's value when scrubbed, and the last frame's time once the animation has
        ended (meshcat then resets its actions to 0 but leaves the arm at the last pose).
        Frame ``f`` of a segment shows the trial at ``f / (frames - 1)`` of its duration.
        """
        legend = [
            {"k": k, "color": f"#{_PATH_COLORS[n % len(_PATH_COLORS)]:06x}"}
            for n, k in enumerate(self.iterations)
        ]
        trial = self.trial_duration or self.segment
        frame = 1.0 / self.fps
        return f"""<div id="exo-ilc-cue" style="position: absolute; left: 12px; top: 10px;
 font: 16px sans-serif; background: rgba(255,255,255,0.85); padding: 6px 10px;
 border-radius: 4px">{html.escape(self.plant)} plant</div>
<script>
(function () {{
  var legend = {json.dumps(legend)}, segment = {self.segment!r};
  var trial = {trial!r}, frame = {frame!r};
  var cue = document.getElementById("exo-ilc-cue");
  function update() {{
    var an = viewer.animator;
    var t = an && typeof an.time === "number" ? an.time : 0;
    var i = Math.min(legend.length - 1, Math.max(0, Math.floor(t / segment)));
    var f = Math.min(1, Math.max(0, (t - i * segment) / Math.max(segment - frame, frame)));
    var parts = legend.map(function (e, j) {{
      var s = '<span style="color:' + e.color + '">&#9679; ' + e.k + '</span>';
      return j === i ? '<b style="font-size:20px">' + s + '</b>' : s;
    }});
    cue.innerHTML = "{html.escape(self.plant)} plant, iteration " + legend[i].k +
      " &nbsp; t = " + (f * trial).toFixed(1) + " s<br>" + parts.join(" &nbsp; ") +
      '<br><span style="color:#2e9e3e">&#9679; ghost and path: reference q_d</span>';
  }}
  setInterval(update, 100);
  update();
}})();
</script>"""

    def static_html(self) -> str:
        """The self-contained HTML page, with the iteration cue."""
        return self.window.static_html(overlay=self.overlay())

    def write_html(self, path) -> Path:
        """Write the HTML page atomically.

        Parameters
        ----------
        path : str or os.PathLike
            HTML file to write.
        """
        from exo_ilc.io import atomic_write_bytes

        path = Path(path)
        atomic_write_bytes(path, self.static_html().encode())
        return path

    def _repr_html_(self) -> str:
        """Inline display in Jupyter: the static page in an iframe (no server)."""
        doc = html.escape(self.static_html(), quote=True)
        return f'<iframe srcdoc="{doc}" style="width: 100%; height: 480px; border: none"></iframe>'


def build_playback(data: PlaybackData, speed: float = 1.0, fps: int = 30) -> Playback:
    """Record the playback scene of ``data``: arm, ghost, hand paths, iteration label.

    Parameters
    ----------
    data : PlaybackData
    speed : float
        1.0 plays in real time; 2.0 twice as fast.
    fps : int
        Animation frames per second of wall-clock time.

    Returns
    -------
    Playback
    """
    if not (np.isfinite(speed) and 0.05 <= speed <= 20):
        raise ExoIlcInputError(f"speed must be in [0.05, 20], got {speed!r}")
    if not (isinstance(fps, int) and 5 <= fps <= 120):
        raise ExoIlcInputError(f"fps must be an integer in [5, 120], got {fps!r}")
    if not data.q:
        raise ExoIlcInputError("no iteration to play")
    arm = ArmModel.load(data.urdf)
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    real = MeshcatVisualizer(arm.model, arm.collision_model, arm.visual_model)
    real.initViewer(viewer=vis)
    real.loadViewerModel(rootNodeName="arm")
    ghost = MeshcatVisualizer(arm.model, arm.collision_model, arm.visual_model)
    ghost.initViewer(viewer=vis)
    ghost.loadViewerModel(rootNodeName="ghost", visual_color=_GHOST_RGBA)
    # The camera node lives in three.js's y-up frame: (x, z, -y) of ours. Front-right view.
    vis["/Cameras/default/rotated/<object>"].set_property("position", [0.9, 0.35, 0.75])
    vis["/Cameras/default"].set_transform(_translation([0.0, 0.0, -0.25]))

    model, pdata = arm.model, arm.model.createData()
    hand = hand_frame(model)
    if hand is None:
        raise ExoIlcInputError(f"{data.urdf}: no frame {HAND_FRAME!r} to draw the hand path")

    def hand_path(qs):
        pts = np.empty((len(qs), 3))
        for i, q in enumerate(qs):
            pin.framesForwardKinematics(model, pdata, q)
            pts[i] = pdata.oMf[hand].translation
        return pts

    # Time base: frame f shows trial time (f mod frames_per_trial) * speed / fps.
    T = float(data.t[-1])
    frames_per_trial = max(2, int(round(T / speed * fps)))
    sample_idx = np.minimum(
        np.round(np.linspace(0, len(data.t) - 1, frames_per_trial)).astype(int), len(data.t) - 1
    )
    ref_q = data.q_ref[sample_idx]
    vis["paths/reference"].set_object(
        mg.Line(mg.PointsGeometry(hand_path(ref_q).T), mg.LineBasicMaterial(color=_REF_PATH_COLOR))
    )
    iterations = sorted(data.q)
    for n, k in enumerate(iterations):
        pts = hand_path(data.q[k][sample_idx]).T
        color = _PATH_COLORS[n % len(_PATH_COLORS)]
        vis[f"paths/iteration_{k}"].set_object(
            mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=color, linewidth=2))
        )
        # A marker per iteration above the shoulder; the playing one rises (3-D cue).
        marker = mg.Mesh(mg.Sphere(0.02), mg.MeshLambertMaterial(color=color))
        vis[f"markers/iteration_{k}"].set_object(marker)

    def marker_at(m: int, active: bool) -> np.ndarray:
        y = 0.06 * (m - (len(iterations) - 1) / 2)
        return np.array([0.0, y, 0.30 if active else 0.22])

    anim = Animation(default_framerate=fps)
    frame = 0
    for n, k in enumerate(iterations):
        qs = data.q[k][sample_idx]
        for i in range(frames_per_trial):
            with anim.at_frame(vis, frame) as f:
                real.viewer = f
                real.display(qs[i])
                ghost.viewer = f
                ghost.display(ref_q[i])
                if i in (0, frames_per_trial - 1):
                    # Only the current iteration's label and path are in view.
                    for m, other in enumerate(iterations):
                        shown = m == n
                        f[f"markers/iteration_{other}"].set_transform(
                            _translation(marker_at(m, shown))
                        )
                        f[f"paths/iteration_{other}"].set_transform(
                            _translation(np.zeros(3) if shown else _HIDDEN)
                        )
            frame += 1
    real.viewer = vis
    ghost.viewer = vis
    real.display(data.q[iterations[0]][0])
    ghost.display(data.q_ref[0])
    vis.set_animation(anim, play=True, repetitions=0)
    return Playback(
        window, vis, frame / fps, iterations, frames_per_trial / fps, data.plant, T, fps
    )
