"""The closing part of every ``graspd`` help text: exit status and examples.

Kept apart from the sub-command modules so that ``graspd --help`` and each ``graspd CMD --help``
say the same things in the same form; a sub-command module may carry its own ``EPILOG`` (view,
metrics), which wins.
"""

from __future__ import annotations

MAIN = """\
exit status: 0 done, 1 a one-line error (bad input, refused, failed), 2 bad usage,
130 interrupted, 141 the reader of the output went away (piped into head).
"no object found" is an answer (0), not an error.

examples:
  graspd plan                                   # list the bundled samples
  graspd plan --sample nut --out nut.png        # plan, and draw the plan
  graspd demo --hand bh8-280                    # the whole grasp on the fake hand
  graspd run --config config/demo.toml          # the daemon; then graspctl, graspd view
  graspd config check /etc/graspd/graspd.toml   # is this file valid?

Set NO_COLOR to turn colours off. "graspd COMMAND --help" says more.
"""

EPILOGS = {
    "plan": """\
The picture (--out) draws the best configuration (--top N for more, --draw-all for every
pair, triplet and configuration), a legend for every mark and a scale bar; Q: lower is better.

exit status: 0 planned (also when nothing is graspable), 1 unreadable image or bad config,
2 bad usage.

examples:
  graspd plan --sample rabbit --out rabbit.png --top 3
  graspd plan top.png --mm-per-px 0.3 --json | jq '.configurations[0]'
""",
    "demo": """\
exit status: 0 the object was held, 1 it was not (the verdict line says why), 2 bad usage.

examples:
  graspd demo                                  # nut on the BH8-262 fake
  graspd demo --hand bh8-280 --sample ring --out ring.png
""",
    "run": """\
The hand's initialisation (HI) takes about 20 s on a real BH8-262: the log says when it starts.

exit status: 0 stopped by SIGTERM/SIGINT (hand stopped first), 1 failed to start (the log's
start_failed line says why).

examples:
  graspd run --config config/demo.toml
  systemctl start graspd          # systemd/graspd.service
""",
    "ros-bridge": """\
Topics and services are under ros.namespace (default /bhand); graspd.ros.node lists them. The
bridge keeps retrying while the daemon is away (said on /diagnostics) and never replays a
command; execute, open and reset need the bridge's user to be a daemon operator.

exit status: 0 stopped by SIGTERM/SIGINT, 1 rclpy missing (the line says how to install it)
or a bad config.

examples:
  pip install 'graspd[ros]'
  graspd ros-bridge --config config/demo.toml
  ros2 service call /bhand/execute_rank_2 std_srvs/srv/Trigger
""",
    "fake-hand": """\
exit status: 0 stopped by SIGTERM/SIGINT, 1 bad option, 2 bad usage.

examples:
  graspd fake-hand --model bh8-262 --object box
  graspd fake-hand --model bh8-280 --fault 'drop@3'
""",
    "calibrate": """\
exit status: 0 fitted (and written with --write), 1 no board found or bad input, 2 bad usage.

examples:
  graspd calibrate board.png --board 9x6 --square-mm 25 --out found.png   # look first
  graspd calibrate board.png --board 9x6 --square-mm 25 --config graspd.toml --write
""",
    "bench": """\
exit status: 0 measured, 1 bad input (unknown sample, --plot without matplotlib), 2 bad usage.

examples:
  graspd bench --quick
  graspd bench --json docs/bench.json --plot docs/bench-scaling.png
""",
    "config": """\
exit status: 0 the file is valid, 1 it is not (one line names the key and says why),
2 bad usage.

examples:
  graspd config check config/graspd.toml
  graspd config show --config config/demo.toml   # every key, with the file applied
""",
    "history": """\
exit status: 0 summarised (also an empty log), 1 unreadable log or bad config, 2 bad usage.

examples:
  graspd history                                 # the default log ([history] path)
  graspd history --db trials.db --last 20 --json
""",
    "learn": """\
exit status: 0 fitted (and written with --write), 1 too few executions or both verdicts
missing, unreadable log or config, 2 bad usage.

examples:
  graspd trials --samples all --n 10 --db trials.db && graspd learn --db trials.db
  graspd learn --db trials.db --write config/graspd.toml   # then [ranking] policy = "learned"
""",
    "trials": """\
exit status: 0 the trials ran (whatever their verdicts), 1 bad samples or config, 2 bad usage.

examples:
  graspd trials --samples nut,rectangle --n 5 --pose-noise-mm 0,2
  graspd trials --samples all --ranks 3 --n 10 --jobs 2 --db trials.db --json trials.json
""",
}

CTL = """\
exit status: 0 done (execute: the object is held), 1 refused or failed (one line on stderr
says why), 2 bad usage, 3 the daemon is not running or not reachable, 141 the reader of the
output went away.

examples:
  graspctl --config config/demo.toml status
  graspctl plan && graspctl execute 1          # grasp with rank 1, follow it to the verdict
  graspctl watch --json | jq .                 # every state, plan and action event
  graspctl estop; graspctl reset               # reset re-initialises the hand (about 20 s)
  graspctl hand; graspctl frame now.png --annotate
  graspctl history --last 5                    # the last executions and success by object
"""
