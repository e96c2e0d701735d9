"""The paper's Tables 1 and 2 (Marfil et al., section 5), for printing beside a run's tables.

Values as printed: counts, mean confidences (0-1), mean error and its std (metres), fps. `None` where the
paper leaves the cell empty.
"""

from __future__ import annotations

_COLS = ("faceRecog", "LIDAR", "objDetect", "RFID", "Fused")


def _t(id_count: list, id_conf: list, type_count: list, type_conf: list, err: list, std: list,
       fps: list) -> dict:
    return {c: {"id_count": id_count[i], "id_conf_mean": id_conf[i], "type_count": type_count[i],
                "type_conf_mean": type_conf[i], "err_mean": err[i], "err_std": std[i], "fps": fps[i]}
            for i, c in enumerate(_COLS)}


N = None
PAPER = {
    "away": {  # Table 1: the person moves away from the robot
        "person": _t([4, 0, 0, 132, 1649], [0.893, N, N, 1.0, 1.0], [4, 1304, 209, 132, 1649],
                     [0.893, 0.18, 0.99, 1.0, 1.0], [0.12, 0.09, 0.18, 0.44, 0.08],
                     [0.01, 0.04, 0.11, 0.11, 0.05], [0.06, 20.17, 3.23, 2.04, 25.51]),
        "chair": _t([0, 0, 0, 0, 0], [N] * 5, [0, 0, 437, 0, 437], [N, N, 0.942, N, 0.959],
                    [N, N, 0.54, N, 0.54], [N, N, 0.36, N, 0.46], [0, 0, 6.76, 0, 6.76]),
    },
    "closer": {  # Table 2: the person moves closer to the robot
        "person": _t([2, 0, 0, 96, 844], [0.881, N, N, 1.0, 1.0], [2, 1257, 152, 96, 1507],
                     [0.881, 0.168, 0.973, 1.0, 0.676], [0.06, 0.10, 0.14, 0.65, 0.10],
                     [0.01, 0.01, 0.04, 0.09, 0.03], [0.03, 18.27, 2.21, 1.40, 21.91]),
        "chair": _t([0, 0, 0, 0, 0], [N] * 5, [0, 0, 497, 0, 497], [N, N, 0.944, N, 0.963],
                    [N, N, 0.53, N, 0.53], [N, N, 0.39, N, 0.43], [0, 0, 7.23, 0, 7.23]),
    },
}
