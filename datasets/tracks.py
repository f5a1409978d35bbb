"""Point tracks from verified two-view matches, checked against the multi-view geometry.

`link`: a union-find over (image, keypoint) nodes joins every verified match (as COLMAP's
global mapper, OpenSfM and openMVG's TracksBuilder do). Keypoints of one image at the same
position (SIFT gives a keypoint one descriptor per dominant orientation) are one node. A
track that still holds two keypoints of one image is dropped: it joins two points.

`consistent`: the tracks' observations that a projective reconstruction of all the frames
explains within `max_px` (no truth is used). Projective cameras are found incrementally: two
frames from their fundamental matrix (Hartley-Zisserman 2003, Result 9.14), every further
frame by DLT resection with RANSAC on the tracks already triangulated (Sect. 7.1), the
points by linear triangulation (datasets.vgg.triangulate); then cameras and points are
re-estimated in turn while the worst observation of a track that does not fit is dropped.
A track left with fewer than `min_views` observations is dropped.
"""
from __future__ import annotations

import numpy as np

from bench.types import InputError
from datasets.vgg import triangulate

#: RANSAC draws per resected frame at most (6 correspondences each).
RESECTION_DRAWS = 300
#: Rounds of re-estimating cameras and points over all frames, the threshold halving from
#: LOOSE x max_px (used while frames are added) to max_px.
REFINE_ROUNDS = 4
LOOSE = 4.0


def link(keypoints: list[np.ndarray], matches: dict[tuple[int, int], np.ndarray]
         ) -> np.ndarray:
    """Tracks (M, N, 2), NaN where unseen, from keypoints (M lists of (K_m, 2) pixels) and
    verified matches {(a, b): (K, 2) keypoint indices of frames a and b}."""
    offsets = np.cumsum([0] + [len(k) for k in keypoints])
    frame = np.repeat(np.arange(len(keypoints)), np.diff(offsets))
    xy = np.concatenate(keypoints) if offsets[-1] else np.empty((0, 2))
    parent = np.arange(offsets[-1])

    def root(x: int) -> int:
        r = x
        while parent[r] != r:
            r = parent[r]
        while parent[x] != r:  # path compression
            parent[x], x = r, parent[x]
        return r

    def join(u: int, v: int) -> None:
        ru, rv = root(u), root(v)
        if ru != rv:
            parent[max(ru, rv)] = min(ru, rv)

    # the same position in one image: one node (several orientations of one keypoint)
    key = np.rec.fromarrays([frame, xy[:, 0], xy[:, 1]]) if len(xy) else np.empty(0)
    order = np.argsort(key, kind="stable")
    same = np.flatnonzero(key[order][1:] == key[order][:-1])
    for i in same:
        join(int(order[i]), int(order[i + 1]))
    for (a, b), pairs in matches.items():
        for u, v in np.asarray(pairs, dtype=np.int64):
            join(int(offsets[a] + u), int(offsets[b] + v))
    roots = np.array([root(x) for x in range(len(parent))], dtype=np.int64)
    # one keypoint per (track, frame): repeated positions count once
    uniq = np.unique(np.c_[roots, frame, xy], axis=0) if len(roots) else np.empty((0, 4))
    track_ids, inverse = np.unique(uniq[:, 0], return_inverse=True)
    per_frame = np.zeros((len(track_ids), len(keypoints)), dtype=np.int64)
    np.add.at(per_frame, (inverse, uniq[:, 1].astype(np.int64)), 1)
    good = (per_frame.max(axis=1, initial=0) == 1) & (per_frame.sum(axis=1) >= 2)
    new_id = np.full(len(track_ids), -1)
    new_id[good] = np.arange(good.sum())
    tracks = np.full((len(keypoints), int(good.sum()), 2), np.nan)
    keep = new_id[inverse] >= 0
    tracks[uniq[keep, 1].astype(np.int64), new_id[inverse[keep]]] = uniq[keep, 2:]
    return tracks


def _normalizer(x: np.ndarray) -> np.ndarray:
    """The similarity T (3, 3) taking points x (n, d) to centroid 0, RMS distance sqrt(d)."""
    d = x.shape[1]
    centre = x.mean(axis=0)
    scale = np.sqrt(d) / max(np.sqrt(((x - centre) ** 2).sum(axis=1).mean()), 1e-12)
    T = np.eye(d + 1) * scale
    T[:d, d], T[d, d] = -scale * centre, 1.0
    return T


def resect(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The camera P (3, 4) with x ~ P X by the normalized DLT, points X (n, 3), pixels x (n, 2)."""
    TX, Tx = _normalizer(X), _normalizer(x)
    Xh = np.c_[X, np.ones(len(X))] @ TX.T
    xh = np.c_[x, np.ones(len(x))] @ Tx.T
    zero = np.zeros_like(Xh)
    A = np.concatenate([np.c_[Xh, zero, -xh[:, :1] * Xh],
                        np.c_[zero, Xh, -xh[:, 1:2] * Xh]])
    P = np.linalg.eigh(A.T @ A)[1][:, 0].reshape(3, 4)  # A's null vector, normalized data
    return np.linalg.solve(Tx, P @ TX)


def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) of points X (n, 3) under P (3, 4)."""
    h = X @ P[:, :3].T + P[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return h[:, :2] / h[:, 2:]


def _resect_robust(X: np.ndarray, x: np.ndarray, max_px: float, rng: np.random.Generator
                   ) -> np.ndarray | None:
    """P from the largest set of correspondences fitting within max_px (RANSAC, then DLT on
    the inliers), or None when fewer than 12 fit."""
    best, draws, k = np.zeros(len(X), dtype=bool), RESECTION_DRAWS, 0
    while k < draws:
        pick = rng.choice(len(X), 6, replace=False)
        inl = np.linalg.norm(project(resect(X[pick], x[pick]), X) - x, axis=1) <= max_px
        if inl.sum() > best.sum():
            best = inl  # enough draws for a 99.9% chance of one all-inlier sample
            all_in = min(best.mean() ** 6, 1 - 1e-12)
            draws = min(RESECTION_DRAWS, int(np.ceil(np.log(1e-3) / np.log1p(-all_in))))
        k += 1
    if best.sum() < 12:
        return None
    P = resect(X[best], x[best])
    inl = np.linalg.norm(project(P, X) - x, axis=1) <= max_px
    return resect(X[inl], x[inl]) if inl.sum() >= 12 else None


def _two_view(F: np.ndarray) -> np.ndarray:
    """Cameras (2, 3, 4) [I | 0] and [[e']_x F | e'] of the fundamental matrix F (x2' F x1 = 0)."""
    e = np.linalg.svd(F.T)[2][-1]  # F^T e' = 0
    ex = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return np.stack([np.eye(3, 4), np.c_[ex @ F, e]])


def _triangulate(P: np.ndarray, tracks: np.ndarray, ok: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) of the tracks with >= 2 usable observations (`ok` (M, N), frames with a
    camera), NaN rows for the others; and every observation's distance (M, N) px, NaN where
    there is no point or no observation."""
    N = tracks.shape[1]
    X, dist = np.full((N, 3), np.nan), np.full(ok.shape, np.nan)
    use = np.flatnonzero(ok.sum(axis=0) >= 2)
    if len(use):
        masked = np.where(ok[:, use, None], tracks[:, use], np.nan)
        X[use], _ = triangulate(P, masked)
    for m in np.flatnonzero(~np.isnan(P[:, 0, 0])):
        dist[m] = np.linalg.norm(project(P[m], X) - tracks[m], axis=1)
    return X, dist


def consistent(tracks: np.ndarray, fundamentals: dict[tuple[int, int], np.ndarray],
               max_px: float, min_views: int, seed: int = 0) -> np.ndarray:
    """The observations (M, N) mask of `tracks` that one projective reconstruction explains
    within max_px px, keeping tracks of at least min_views observations (see the module
    docstring). fundamentals: {(a, b): F} with x_b^T F x_a = 0, of the verified pairs; the
    reconstruction starts from the pair sharing the most tracks. Raises InputError when no
    pair or no frame can be placed."""
    M = tracks.shape[0]
    seen = ~np.isnan(tracks[..., 0])
    if not fundamentals:
        raise InputError("no verified image pair has a fundamental matrix (all are planar, "
                         "panoramic or degenerate); give frames with parallax between them")
    rng = np.random.default_rng(seed)
    a, b = max(fundamentals, key=lambda p: (seen[p[0]] & seen[p[1]]).sum())
    P = np.full((M, 3, 4), np.nan)
    P[[a, b]] = _two_view(fundamentals[a, b])
    placed, failed = np.zeros(M, dtype=bool), np.zeros(M, dtype=bool)
    placed[[a, b]] = True
    loose = LOOSE * max_px  # while frames are added, the cameras are still rough
    X = _refine(P, tracks, seen & placed[:, None], placed, loose)[1]
    while True:
        todo = np.flatnonzero(~placed & ~failed)
        if not len(todo):
            break
        good = ~np.isnan(X[:, 0])
        m = todo[np.argmax((seen[todo] & good).sum(axis=1))]
        use = seen[m] & good
        Pm = _resect_robust(X[use], tracks[m, use], loose, rng) if use.sum() >= 12 else None
        if Pm is None:  # tried again once another frame is placed
            failed[m] = True
            continue
        P[m], placed[m] = Pm, True
        failed[:] = False
        X = _refine(P, tracks, seen & placed[:, None], placed, loose)[1]
    ok = seen & placed[:, None]
    for r in range(REFINE_ROUNDS):
        ok, _ = _refine(P, tracks, ok, placed, max(max_px, loose / 2 ** (r + 1)))
    ok, _ = _prune(P, tracks, ok, max_px)
    return ok & (ok.sum(axis=0) >= min_views)[None]


def _refine(P: np.ndarray, tracks: np.ndarray, ok: np.ndarray, placed: np.ndarray,
            max_px: float) -> tuple[np.ndarray, np.ndarray]:
    """One round: prune the observations beyond max_px, then re-resect every placed frame
    (P in place) from its remaining ones; the observations kept and their points."""
    ok, X = _prune(P, tracks, ok, max_px)
    for m in np.flatnonzero(placed):
        use = ok[m] & ~np.isnan(X[:, 0])
        if use.sum() >= 12:
            P[m] = resect(X[use], tracks[m, use])
    return ok, X


def _prune(P: np.ndarray, tracks: np.ndarray, ok: np.ndarray, max_px: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """`ok` without, track by track, the worst observation while one lies beyond max_px
    (re-triangulating that track in between), and the points (N, 3) of the result."""
    ok = ok.copy()
    X, dist = _triangulate(P, tracks, ok)
    todo = np.arange(tracks.shape[1])
    while len(todo):
        d = np.where(ok[:, todo], np.nan_to_num(dist[:, todo], nan=np.inf), -1.0)
        worst = np.argmax(d, axis=0)
        bad = d[worst, np.arange(len(todo))] > max_px
        todo, worst = todo[bad], worst[bad]
        ok[worst, todo] = False
        X[todo], dist[:, todo] = _triangulate(P, tracks[:, todo], ok[:, todo])
    return ok, X
