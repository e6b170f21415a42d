"""The study's published reference numbers (thesis chapter 4 and appendix A; shared/reference/thesis-numbers.md).

Protocol behind them: random 80/20 split of 100 Hz samples, test set standardised with its own
statistics, 3×100 sigmoid MLP, RMSprop 1e-3, 3200 epochs; participants 3 and 6 only.
"""

TABLE_4_2 = {  # six inputs, own participant's data
    "participant 3": {"r2_v": 0.700, "r2_omega": 0.635, "mse_v": 0.007, "mse_omega": 0.734},
    "participant 6": {"r2_v": 0.784, "r2_omega": 0.673, "mse_v": 0.012, "mse_omega": 1.816},
}
TABLE_4_3 = {  # planar inputs Fx, Fz, Ty
    "participant 3": {"r2_v": 0.374, "r2_omega": 0.389, "mse_v": 0.014, "mse_omega": 1.230},
    "participant 6": {"r2_v": 0.329, "r2_omega": 0.107, "mse_v": 0.038, "mse_omega": 4.961},
}
PLANAR_R2_DROP_PCT = (47, 85)  # "R² falls 47–85 % from six inputs"
TABLE_4_4 = {  # cross-participant: decoder → data
    "3 → 6": {"r2_v": -2.687, "r2_omega": -1.577, "mse_v": 0.21, "mse_omega": 14.31},
    "6 → 3": {"r2_v": -3.909, "r2_omega": -4.764, "mse_v": 0.11, "mse_omega": 11.61},
}
DELAY_FINDING = ("v: a 50–100 ms shift improves R² for both participants; 150 ms and more degrades it. "
                 "omega: mixed — participant 3 slightly worse at 50 ms and slightly better at 100 ms; "
                 "participant 6 considerably better at both. Conclusion: 50–100 ms best.")
APPENDIX_A = {  # the data after windowing to 2.5–6 m: robot labels [m/s, rad/s] from the Kanayama controller
    "participant 3": {"samples": 8594, "v_mean": 1.23, "v_std": 0.15, "v_min": 0.42, "v_max": 1.58,
                      "omega_mean": 0.15, "omega_std": 1.36, "omega_min": -7.18, "omega_max": 7.21},
    "participant 6": {"samples": 4576, "v_mean": 1.13, "v_std": 0.24, "v_min": 0.30, "v_max": 1.80,
                      "omega_mean": 0.16, "omega_std": 2.47, "omega_min": -8.71, "omega_max": 8.88},
}
