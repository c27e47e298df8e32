"""Ten lines: the paper's case 3, a smooth-robust-term variant, their metrics and figures."""

import fuzzyftc

faithful = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3"))
smooth = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"controller.robust_term": "tanh"}))
for label, result in (("sign", faithful), ("tanh", smooth)):
    m = result.metrics()
    print(label, "rmse y1 = %.4f" % m["outputs"]["y1"]["rmse"], "chattering u1 = %.1f N·m/s" % m["inputs"]["u1"]["chattering"])
frame = faithful.to_pandas()  # one row per sample: t, x11 ... u1, ua1, eps_hat1 ...
faithful.plot("case3.png")  # the eight panels of the paper's Fig. 5
