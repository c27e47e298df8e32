"""The ambiguity register (SPEC section 2): where the paper is silent or garbled, our reading, and
the alternatives the report runs so that each choice's outcome is shown, not argued."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Alternative:
    label: str
    case: str
    overrides: dict


@dataclass(frozen=True)
class Ambiguity:
    id: str
    seed: str
    reading: str
    alternative: str
    runs: tuple[Alternative, ...] = field(default_factory=tuple)
    note: str = ""


REGISTER = (
    Ambiguity(
        "A1",
        "eq. (38) writes (m_i g r/j_i - k r^2/j_i) sin(x_i1); Spooner-Passino's benchmark has k r^2/(4 j_i)",
        "as written in eq. (38), g = 9.81",
        'plant.params.spring_form = "spooner-passino"',
        (Alternative("spring_form = spooner-passino", "paper-case3", {"plant.params.spring_form": "spooner-passino"}),),
    ),
    Ambiguity(
        "A2",
        "K (error dynamics) and Q (Lyapunov) are never given",
        "chosen by the sweep below (K = [p^2, 2p], Q = q I)",
        "any Hurwitz K, any SPD Q",
        note="see the sensitivity map",
    ),
    Ambiguity(
        "A3",
        "Table 3: 'gamma, delta0, eta_t: 2, 1.5' (three names, two values)",
        "gamma = 2, delta0 = 1.5, eta = 1.5; eps_hat(0) = 0, sigma(0) = 1.5, theta(0) = 0",
        "all configurable (controller.*)",
        (Alternative("eta = 2 (the other pairing)", "paper-case3", {"controller.eta": 2.0}),),
    ),
    Ambiguity(
        "A4",
        "fuzzy inputs: eq. (11) says w(x, u_f), Section 4 says (x11, x12, x21, x22); 'fifteen fuzzy systems'",
        "one fuzzy system per subsystem on the 4 states, 5 Gaussian sets each, centres [-3.5, -1.5, 0, 1.5, 3.5], "
        "width 1.6 (625 rules)",
        'fuzzy.inputs = "state+filtered" (u_fi appended with its own 5 sets: 3125 rules)',
        (Alternative("inputs = state+filtered", "paper-case3", {"fuzzy.inputs": "state+filtered"}),),
        note="'fifteen fuzzy systems' is not explained by any layout we can find; with state inputs only, the "
        "filter does not act on the loop (it is integrated and logged)",
    ),
    Ambiguity(
        "A5",
        "Butterworth filter order and cutoff",
        "order 2, omega_c = 1 rad/s (eq. 40)",
        "filter.order 1-5, filter.cutoff (Table 2)",
        (
            Alternative(
                "order 4, state+filtered", "paper-case3", {"fuzzy.inputs": "state+filtered", "filter.order": 4}
            ),
            Alternative(
                "order 1, state+filtered", "paper-case3", {"fuzzy.inputs": "state+filtered", "filter.order": 1}
            ),
        ),
        note="the filter only matters when u_f is a fuzzy input (A4). Table 2 prints a_2 = 3.141 for order 4; "
        "the Butterworth value is 2 + sqrt(2) = 3.414 (a transposition); we use the exact Butterworth coefficients "
        "(closed-form poles, checked against scipy.signal.butter)",
    ),
    Ambiguity(
        "A6",
        "'WGN with centers [0, 1.5] and variance 1.2 applied on both angular positions and angular velocities'",
        "process disturbance d_i(t) in the acceleration channel, N(0, 1.2), drawn per dt and held, seeded",
        "measurement noise on each state (measurement_noise.*); bounded (clipped) noise (disturbance.clip)",
        (
            Alternative("disturbance clipped to ±1 (Assumption 1)", "paper-case3", {"disturbance.clip": 1.0}),
            Alternative("no disturbance", "paper-case3", {"disturbance.kind": "none"}),
            Alternative(
                "measurement noise N(0, 1.2) on all states instead",
                "paper-case3",
                {"disturbance.kind": "none", "measurement_noise.variance": 1.2},
            ),
        ),
    ),
    Ambiguity(
        "A7",
        "Table 5 'Loss of effectiveness 87%'",
        "rho = 0.87 (the effectiveness that remains)",
        "rho = 0.13",
        (Alternative("rho = 0.13", "paper-case2", {"faults.3.rho": 0.13}),),
    ),
    Ambiguity(
        "A8",
        "drift '0.7*t'",
        "absolute time t, active for t >= T_f (a 3.5 N·m step at onset)",
        'drift from onset, 0.7 (t - T_f) (faults[i].origin = "onset")',
        (Alternative("drift from onset", "paper-case3", {"faults.1.origin": "onset"}),),
    ),
    Ambiguity(
        "A9",
        "the four faults of a table are 'applied at the same time'",
        "u^f = rho u + (bias + drift + accuracy) on both actuators from T_f = 5 s; Table 6 expressions use the "
        "global states x11, x12, x21 for both actuators",
        "per-actuator fault lists with their own onset and end ([[faults]] target/start/end)",
        (Alternative("faults on u1 only", "paper-case3", {f"faults.{i}.target": "u1" for i in range(4)}),),
    ),
    Ambiguity(
        "A10",
        "'time-varying sensor faults' in cases 2 and 3, never specified",
        "none in the paper presets",
        "sensor faults (bias, drift, gain, noise, stuck) from the fault library ([[sensor_faults]])",
        note="an example with sensor faults is in examples/",
    ),
    Ambiguity(
        "A11",
        "horizon not given; 'sample time Ts = 0.01'",
        "T = 20 s, dt = 0.01 s",
        "any (sim.T, sim.dt)",
        (
            Alternative("T = 40 s", "paper-case3", {"sim.T": 40.0}),
            Alternative("dt = 0.001 s", "paper-case3", {"sim.dt": 0.001}),
        ),
    ),
    Ambiguity(
        "A12",
        "how the loop is discretised",
        "continuous: plant, filter and adaptive states by fixed-step RK4, the law evaluated at every stage",
        "sampled: law once per dt (ZOH), adaptive laws by forward Euler, plant by RK4 with substeps",
        (Alternative("sampled, 4 substeps", "paper-case3", {"sim.mode": "sampled", "sim.substeps": 4}),),
    ),
    Ambiguity(
        "A13",
        "Remark 4 mentions a Nussbaum-type function that the design never uses",
        "not implemented",
        "—",
        note="the control law (14)-(18) contains no Nussbaum function; we implement the law as stated",
    ),
)
