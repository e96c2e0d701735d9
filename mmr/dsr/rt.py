"""Transforms along the RT tree, as DSR's RT API computes them.

An RT edge parent->child carries `rt_translation` (millimetres, DSR's unit) and `rt_rotation_euler_xyz`
(radians); the child's pose in the parent is the homogeneous matrix T * Rx * Ry * Rz. `RTTree.transform(
dst, src)` is the 4x4 matrix taking points in `src`'s frame to `dst`'s frame (translation in mm), found
through the nodes' common ancestor; results are cached and the cache is dropped whenever an RT edge, a
`parent`/`level` attribute or a node changes (the graph's `rt_version`).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from mmr.dsr.graph import DsrError, Graph


def rt_matrix(translation_mm: object, euler_xyz: object) -> np.ndarray:
    """4x4 T * Rx(rx) * Ry(ry) * Rz(rz); translation in mm, angles in radians."""
    tx, ty, tz = (float(v) for v in translation_mm)  # type: ignore[attr-defined]
    rx, ry, rz = (float(v) for v in euler_xyz)  # type: ignore[attr-defined]
    cx, sx = math.cos(rx), math.sin(rx)
    cy, sy = math.cos(ry), math.sin(ry)
    cz, sz = math.cos(rz), math.sin(rz)
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rot_x @ rot_y @ rot_z
    m[:3, 3] = (tx, ty, tz)
    return m


def euler_xyz(rotation: np.ndarray) -> tuple[float, float, float]:
    """The (rx, ry, rz) with rotation = Rx * Ry * Rz (the inverse of rt_matrix's rotation)."""
    r = rotation
    ry = math.asin(max(-1.0, min(1.0, float(r[0, 2]))))
    if abs(r[0, 2]) < 1 - 1e-9:
        rx = math.atan2(-float(r[1, 2]), float(r[2, 2]))
        rz = math.atan2(-float(r[0, 1]), float(r[0, 0]))
    else:  # gimbal lock: put everything on rx
        rx = math.atan2(float(r[2, 1]), float(r[1, 1]))
        rz = 0.0
    return rx, ry, rz


class RTTree:
    """RT queries on a graph replica, cached per `graph.rt_version`."""

    def __init__(self, graph: Graph, max_depth: int = 256) -> None:
        self.graph = graph
        self.max_depth = max_depth
        self._cache: dict[tuple[int, int], np.ndarray] = {}
        self._version = -1
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def _chain(self, nid: int) -> tuple[list[tuple[int, np.ndarray]], int]:
        """[(node, pose of node in its parent), ...] from nid up to the top (excluded), and the top."""
        chain: list[tuple[int, np.ndarray]] = []
        seen = {nid}
        cur = nid
        while True:
            up = self.graph.rt_parent(cur)
            if up is None:
                return chain, cur
            parent, edge = up
            tr, rot = edge.get("rt_translation"), edge.get("rt_rotation_euler_xyz")
            if tr is None or rot is None or len(tr) != 3 or len(rot) != 3:
                raise DsrError(f"RT edge {parent}->{cur} lacks a 3-element rt_translation or "
                               "rt_rotation_euler_xyz")
            chain.append((cur, rt_matrix(tr, rot)))
            if parent in seen or len(chain) > self.max_depth:
                raise DsrError(f"RT edges form a cycle through node {parent}")
            seen.add(parent)
            cur = parent

    def _to_top(self, nid: int) -> tuple[int, dict[int, np.ndarray]]:
        """The top of nid's RT tree and, for nid and each ancestor, its pose in that top frame."""
        chain, top = self._chain(nid)
        poses: dict[int, np.ndarray] = {top: np.eye(4)}
        acc = np.eye(4)
        for node, m in reversed(chain):
            acc = acc @ m
            poses[node] = acc
        return top, poses

    def transform(self, dst: int | str, src: int | str) -> np.ndarray:
        """The 4x4 matrix taking coordinates in `src`'s frame (mm) to `dst`'s frame."""
        g = self.graph
        d, s = g.id_of(dst), g.id_of(src)
        if d is None or s is None:
            raise DsrError(f"RT transform: no such node {dst if d is None else src!r}")
        with self._lock:
            if self._version != g.rt_version:
                self._cache.clear()
                self._version = g.rt_version
            hit = self._cache.get((d, s))
            if hit is not None:
                self.hits += 1
                return hit.copy()
        self.misses += 1
        top_d, poses_d = self._to_top(d)
        top_s, poses_s = self._to_top(s)
        if top_d != top_s:
            raise DsrError(f"RT transform: nodes {d} and {s} are in different RT trees")
        m = np.linalg.inv(poses_d[d]) @ poses_s[s]
        with self._lock:
            if self._version == g.rt_version:
                self._cache[(d, s)] = m
        return m.copy()

    def pose(self, dst: int | str, src: int | str) -> tuple[np.ndarray, tuple[float, float, float]]:
        """The position of `src`'s origin in `dst`'s frame (metres) and its rotation (rx, ry, rz)."""
        m = self.transform(dst, src)
        return m[:3, 3] / 1000.0, euler_xyz(m[:3, :3])

    def transform_point(self, dst: int | str, src: int | str, point_mm: object) -> np.ndarray:
        p = np.ones(4)
        p[:3] = np.asarray(point_mm, dtype=float)
        return (self.transform(dst, src) @ p)[:3]
