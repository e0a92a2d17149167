"""The ``furuta`` verbs, one module each: ``add_parser(sub)`` and ``run(args) -> exit code``.

The command imports only the module of the verb it runs (a verb's libraries are
numpy, scipy, rclpy: seconds to import); the others appear in ``furuta --help``
by their one-line summary here.
"""

#: verb -> its one-line summary, in the order ``furuta --help`` lists them.
SUMMARIES: dict[str, str] = {
    "model": 'linear model (eq. 3) and its discretisation',
    "nominal": "a nominal furuta_sim parameter file from a rig's physical description",
    "params": 'list parameters; write or check params/*.yaml',
    "run": 'run the node graph on a scenario',
    "analyze": 'metrics of a recorded run (any contract bag)',
    "gap": 'sim-to-real gap diagnosis of a bag (or: gap validate)',
    "bag": 'info, play or export a bag',
    "report": "HTML report with the seed's plots",
    "bench": ("real-time loop latency and lockstep speed, each against a baseline measured "
              "in the same run"),
    "param": "list, get, set, describe, dump or load a running node's parameters (ros2 param)",
    "topic": "list, echo or hz the graph's topics (ros2 topic)",
    "dashboard": "the operator page: live plots, parameters, recording, experiments",
    "demo": 'the seed scenario on the simulated plant, with bag, report and summary',
}
