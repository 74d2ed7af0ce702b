"""The rows of the held-out comparison (:mod:`dualarm_gym.experiments.heldout`): each row's label
and kind, the analytic controllers, and where each made row's file or folder is."""

from __future__ import annotations

# row -> (label, kind); the learned rows' folders are <task>_<jacobian><suffix>
_CONTACT = "residual PPO on the best analytic row, contact-force reward"
ROWS: dict[str, tuple[str, str]] = {
    "paper": ("analytic paper", "fixed"),
    "tuned": ("analytic tuned", "fixed"),
    "tare": ("analytic tuned, F/T tared", "fixed"),
    "adaptive": ("adaptive impedance (Jung et al. 2004), tared", "fixed"),
    "indirect": ("indirect adaptive (Seraji & Colbaugh 1997), tared", "fixed"),
    "constant": ("best constant residual", "fixed"),
    "constant_best": ("best constant residual on the best analytic row", "fixed"),
    "oracle": ("per-condition oracle", "oracle"),
    "oracle_best": ("per-condition oracle on the best analytic row", "oracle"),
    "residual": ("residual PPO (gains)", "learned"),
    "impedance": ("VICES-style PPO (impedance)", "learned"),
    "delta_pose": ("delta-pose PPO", "learned"),
    "residual_best": ("residual PPO on the best analytic row", "learned"),
    "residual_best_privileged": (_CONTACT, "learned"),
    "residual_best_history": (f"{_CONTACT}, 8-observation history", "learned"),
    "residual_best_force_only": (f"{_CONTACT}, no motion term", "learned"),
    "residual_best_recurrent": (f"{_CONTACT}, LSTM (RecurrentPPO)", "learned"),
    "residual_best_asymmetric": (f"{_CONTACT}, asymmetric critic", "learned"),
    "rma_best": ("RMA student on the best analytic row, contact-force reward", "learned"),
    "residual_score": ("residual PPO on the best analytic row, trained on the score", "learned"),
    "residual_score_fallback": (
        "residual PPO on the best analytic row, trained on the score, with its fallback",
        "learned",
    ),
    "residual_hold": (
        "residual PPO on the best analytic row, trained on the score, a decision held 5 cycles (25 Hz)",
        "learned",
    ),
    "residual_hold_fallback": (
        "residual PPO on the best analytic row, trained on the score, a decision held 5 cycles, with its "
        "fallback",
        "learned",
    ),
    "search": ("policy search on the score on the best analytic row (CMA-ES, linear schedule)", "learned"),
    "search_fallback": ("policy search on the score on the best analytic row, with its fallback", "learned"),
    "search_constant": (
        "policy search on the score from the best constant residual on the best analytic row (CMA-ES, "
        "linear schedule)",
        "learned",
    ),
    "search_constant_fallback": (
        "policy search on the score from the best constant residual on the best analytic row, with its "
        "fallback",
        "learned",
    ),
    "search_cvar": (
        "policy search on the CVaR of the score on the best analytic row (CMA-ES, linear schedule)",
        "learned",
    ),
    "search_cvar_fallback": (
        "policy search on the CVaR of the score on the best analytic row, with its fallback",
        "learned",
    ),
    "search_hold": (
        "policy search on the score on the best analytic row, a decision held 25 cycles (5 Hz)",
        "learned",
    ),
    "search_hold_fallback": (
        "policy search on the score on the best analytic row, a decision held 25 cycles, with its fallback",
        "learned",
    ),
    "distilled_best": ("oracle distilled from a 0.32 s probe on the best analytic row", "learned"),
}
LABELS = {row: label for row, (label, _) in ROWS.items()}  # each row's name in the tables
# The analytic rows' controllers, as env kwargs over the episodes' (the robot side's F/T tare is
# the controller's, not the episode's: robot "fri_tare" is "fri" with the tare); a constant
# residual, an oracle or a policy may be made on any of them but "paper".
ANALYTIC: dict[str, dict[str, str]] = {
    "paper": {"gains": "paper"},
    "tuned": {},
    "tare": {"robot": "fri_tare"},
    "adaptive": {"robot": "fri_tare", "gains": "adaptive"},
    "indirect": {"robot": "fri_tare", "gains": "indirect"},
}
BASE_KEYS = ("robot", "gains")  # the env kwargs that say which analytic controller a row is made on
# rows whose files carry a suffix (baselines/<row>_<task>_<jacobian><suffix>.json)
FILE_SUFFIX = {"constant_best": "_best", "oracle_best": "_best", "distilled_best": "_best"}
FOLDER_SUFFIX = {
    "residual": "",
    "impedance": "_impedance",
    "delta_pose": "_delta_pose",
    "residual_best": "_best",
    "residual_best_privileged": "_best_privileged",
    "residual_best_history": "_best_history",
    "residual_best_force_only": "_best_force_only",
    "residual_best_recurrent": "_best_recurrent",
    "residual_best_asymmetric": "_best_asymmetric",
    "rma_best": "_best_rma",
    "residual_score": "_score",
    "residual_score_fallback": "_score_fallback",
    "residual_hold": "_score_hold",  # train/hyperparams/score_hold.yml
    "residual_hold_fallback": "_score_hold_fallback",
}
OWN_CARDS = {
    "residual_score",
    "residual_score_fallback",
    "residual_hold",
    "residual_hold_fallback",
    "search",
    "search_constant",
    "search_constant_fallback",
    "search_cvar",
    "search_cvar_fallback",
    "search_hold",
    "search_hold_fallback",
}  # rows whose cards are both splits' (experiments/score_cards.py)
