"""3-D playback in meshcat, self-contained HTML replays, report plots and notebook display.

===========================  ===============================================================
server.MeshcatServer         loopback-only meshcat server in a child process
scene.CraneScene             crane (pin visual model), ghost crane, wind arrow, trace, target
playback                     play_live (real time / faster / slower), set_animation (slider)
replay_html.write_replay_html  one offline HTML file playing the run
plots.write_report_plots     sway, hook path, motion/inputs, wind vs forecast, solve time
notebook                     trajectory_png / trajectory_html, registered with IPython on import
match.crane_for              the crane of a trajectory file, joint-name check
===========================  ===============================================================
"""

from crane_pin.view.match import check_joints, crane_for
from crane_pin.view.notebook import register_notebook_display, trajectory_html, trajectory_png
from crane_pin.view.playback import PlaybackReport, build_animation, play_live, set_animation
from crane_pin.view.plots import write_report_plots
from crane_pin.view.replay_html import replay_html, write_replay_html
from crane_pin.view.scene import CraneScene
from crane_pin.view.server import LOOPBACK, MeshcatServer, ViewerError

__all__ = ["LOOPBACK", "CraneScene", "MeshcatServer", "PlaybackReport", "ViewerError",
           "build_animation", "check_joints", "crane_for", "play_live", "replay_html",
           "set_animation", "trajectory_html", "trajectory_png", "write_replay_html",
           "write_report_plots", "register_notebook_display"]

register_notebook_display()
