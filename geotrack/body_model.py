"""The articulated body ("robot") model: forward kinematics and point Jacobians (eq. 3).

A :class:`BodyModel` wraps any MJCF body a user brings. The motion parameters ``q̇`` of the
paper are the velocities of the *tracked* degrees of freedom (columns of MuJoCo's ``nv``
velocity space); joints that are not tracked keep their initial values because their
columns are dropped. A free root joint is allowed: its linear velocity is in the world
frame and its angular velocity in the body frame (MuJoCo's convention), so poses are always
updated with ``mj_integratePos`` rather than by adding to quaternions.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from geotrack.errors import GeoTrackError

__all__ = ["BodyModel"]

_DOFS = {
    mujoco.mjtJoint.mjJNT_FREE: 6,
    mujoco.mjtJoint.mjJNT_BALL: 3,
    mujoco.mjtJoint.mjJNT_SLIDE: 1,
    mujoco.mjtJoint.mjJNT_HINGE: 1,
}


def _one_line(exc: Exception) -> str:
    """MuJoCo's multi-line compiler message on one line."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())


def _compile(load, source: str, folder: Path | None) -> mujoco.MjModel:
    """``load()`` with MuJoCo's errors as one GeoTrackError line naming ``source``; a file
    MuJoCo cannot open is named by its path relative to ``folder`` (None: a string)."""
    try:
        return load()
    except ValueError as exc:
        m = re.search(r"[Ee]rror opening file '([^']*)'", str(exc))
        if m is None:
            raise GeoTrackError(f"{source}: not a valid MJCF model: {_one_line(exc)}") from exc
        if folder is None:
            raise GeoTrackError(
                f"{source} refers to the file {m.group(1)!r}, which cannot be found from a "
                "string; load the model with BodyModel.from_file(path) so that meshes, "
                "textures and includes resolve relative to it"
            ) from exc
        asset = Path(m.group(1))
        raise GeoTrackError(
            f"{source}: missing asset {str(asset if asset.is_absolute() else folder / asset)!r} "
            "(meshes, textures and includes are found relative to the model file); put the "
            "file there or fix its file= (or <compiler meshdir/texturedir>) attribute"
        ) from exc


def _names(model, obj, count, start=0) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) or "" for i in range(start, count)]


class BodyModel:
    """Kinematics of an MJCF body model, restricted to the tracked joints.

    Attributes
    ----------
    model : mujoco.MjModel
        The compiled model (the tracker's own copy).
    nq, nv : int
        Width of ``qpos`` and of MuJoCo's velocity space.
    joint_names : list of str
        All joints, in qpos order.
    tracked_joints : tuple of str
        Joints whose degrees of freedom are estimated.
    dof_indices : ndarray of shape (n_dofs,), int
        Columns of MuJoCo's ``nv`` velocity space that are tracked (the order of ``q̇``).
    n_dofs : int
        Number of tracked degrees of freedom, ``len(dof_indices)``.
    body_names : list of str
        Bodies excluding the world body, in body-id order (``body_names[i]`` has id i + 1).
    site_names : list of str
    """

    def __init__(self, model: mujoco.MjModel, *, tracked_joints: Sequence[str] | None = None):
        self.model = model
        self._data = mujoco.MjData(model)
        self._forward_q = None  # the pose whose kinematics self._data holds
        self._moving = None
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.joint_names = _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
        self.body_names = _names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody, start=1)
        self.site_names = _names(model, mujoco.mjtObj.mjOBJ_SITE, model.nsite)
        if model.njnt == 0:
            raise GeoTrackError(
                "the body model has no joints (nq = 0): nothing to track. Give the tracked "
                "body a <freejoint/> (6-DOF root) and/or hinge, slide or ball joints."
            )
        if tracked_joints is None:
            tracked = tuple(self.joint_names)
        else:
            if isinstance(tracked_joints, str):
                tracked_joints = (tracked_joints,)
            tracked = tuple(tracked_joints)
            unknown = [j for j in tracked if j not in self.joint_names]
            if unknown:
                raise GeoTrackError(
                    f"tracked_joints: unknown joint name(s) {unknown}; "
                    f"valid joints are {self.joint_names}"
                )
            if not tracked:
                raise GeoTrackError(
                    f"tracked_joints is empty: nothing to track. Name at least one of "
                    f"{self.joint_names}, or pass None to track every joint."
                )
        self.tracked_joints = tracked
        # qpos slices (start, name) of the quaternions: free joints (after x, y, z), balls.
        self._quats = [
            (int(model.jnt_qposadr[j]) + (3 if t == mujoco.mjtJoint.mjJNT_FREE else 0), name)
            for j, name in enumerate(self.joint_names)
            if (t := mujoco.mjtJoint(int(model.jnt_type[j])))
            in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL)
        ]
        dofs = []
        for name in tracked:
            j = model.joint(name)
            n = _DOFS[mujoco.mjtJoint(int(j.type[0]))]
            dofs.extend(range(int(j.dofadr[0]), int(j.dofadr[0]) + n))
        self.dof_indices = np.array(sorted(set(dofs)), dtype=int)
        self.n_dofs = len(self.dof_indices)
        # Limited hinge and slide joints are clipped to their range after every update.
        lim = [
            (int(model.jnt_qposadr[j]), *model.jnt_range[j])
            for j in range(model.njnt)
            if model.jnt_limited[j]
            and int(model.jnt_type[j])
            in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        ]
        self._limit_adr = np.array([a for a, _, _ in lim], dtype=int)
        self._limit_lo = np.array([lo for _, lo, _ in lim], dtype=float)
        self._limit_hi = np.array([hi for _, _, hi in lim], dtype=float)
        # The same limits as bounds on the tracked velocity coordinates (hinge and slide
        # joints have one qpos and one dof each).
        dof_of = {int(model.jnt_qposadr[j]): int(model.jnt_dofadr[j]) for j in range(model.njnt)}
        col = {int(d): i for i, d in enumerate(self.dof_indices)}
        pairs = [(i, col[dof_of[a]]) for i, a in enumerate(self._limit_adr) if dof_of[a] in col]
        self._bound_limit = np.array([i for i, _ in pairs], dtype=int)
        self._bound_col = np.array([c for _, c in pairs], dtype=int)
        self._jacp = np.zeros((model.nbody, 3, self.nv))
        self._jacr = np.zeros((model.nbody, 3, self.nv))

    @classmethod
    def from_xml(cls, xml: str, *, tracked_joints: Sequence[str] | None = None) -> BodyModel:
        """Compile a self-contained MJCF string.

        Parameters
        ----------
        xml : str
            MJCF text of the body model. Meshes, textures and ``<include>`` files cannot be
            found from a string: load a model that has them with :meth:`from_file`.
        tracked_joints : sequence of str, optional
            Joints to estimate; default all. Others are held at their initial values.
        """
        if not isinstance(xml, str) or "<mujoco" not in xml:
            raise GeoTrackError(
                f"xml must be MJCF text starting with <mujoco>; got {type(xml).__name__} "
                f"{str(xml)[:60]!r}. For a file on disk use BodyModel.from_file(path)."
            )
        model = _compile(lambda: mujoco.MjModel.from_xml_string(xml), "xml", None)
        return cls(model, tracked_joints=tracked_joints)

    @classmethod
    def from_file(cls, path, *, tracked_joints: Sequence[str] | None = None) -> BodyModel:
        """Compile an MJCF file, resolving its meshes, textures and ``<include>`` files
        relative to it as MuJoCo does (``MjModel.from_xml_path``; a ``<compiler meshdir>``
        or ``texturedir`` is relative to the file too).

        Parameters
        ----------
        path : str or os.PathLike
            The MJCF file of the body model.
        tracked_joints : sequence of str, optional
            Joints to estimate; default all. Others are held at their initial values.

        Raises
        ------
        GeoTrackError
            One line naming the file and the problem; a missing asset or include is named
            by its full path.
        """
        path = Path(path)
        if not path.is_file():
            raise GeoTrackError(
                f"model file {str(path)!r} does not exist; pass the path of an MJCF (.xml) file"
            )
        model = _compile(lambda: mujoco.MjModel.from_xml_path(str(path)), str(path), path.parent)
        return cls(model, tracked_joints=tracked_joints)

    @classmethod
    def from_spec(cls, spec, *, tracked_joints: Sequence[str] | None = None) -> BodyModel:
        """Compile a ``mujoco.MjSpec`` (e.g. ``mujoco.MjSpec.from_file(path)`` edited in
        code). An already compiled ``mujoco.MjModel`` is taken by the constructor,
        ``BodyModel(model, tracked_joints=...)``, which keeps it as the tracker's model."""
        if not isinstance(spec, mujoco.MjSpec):
            raise GeoTrackError(
                f"spec must be a mujoco.MjSpec; got {type(spec).__name__}. For an MjModel use "
                "BodyModel(model), for a file BodyModel.from_file(path)."
            )
        try:
            model = spec.compile()
        except ValueError as exc:
            raise GeoTrackError(f"spec does not compile: {_one_line(exc)}") from exc
        return cls(model, tracked_joints=tracked_joints)

    # -- validation -------------------------------------------------------------------
    def check_qpos(self, qpos, name: str = "qpos") -> np.ndarray:
        """``qpos`` as a float array of shape (nq,); raises GeoTrackError otherwise.

        The quaternions (w, x, y, z) of free and ball joints are returned normalised, as
        MuJoCo's kinematics use them (a unit quaternion is returned unchanged, bit for
        bit); one of zero length is no rotation at all and raises GeoTrackError naming the
        joint.
        """
        q = np.asarray(qpos, dtype=float)
        if q.shape != (self.nq,):
            raise GeoTrackError(
                f"{name} must have shape ({self.nq},) (the model's nq, joints {self.joint_names}); "
                f"got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise GeoTrackError(f"{name} must be finite; found NaN or inf")
        for start, joint in self._quats:
            norm = float(np.linalg.norm(q[start : start + 4]))
            if norm < 1e-9:
                raise GeoTrackError(
                    f"{name}: joint {joint!r} has a zero quaternion "
                    f"{q[start : start + 4].tolist()} (w, x, y, z, qpos[{start}:{start + 4}]); "
                    f"a rotation needs a non-zero one, e.g. [1, 0, 0, 0] for none"
                )
            if abs(norm - 1.0) > 1e-12:
                q = q.copy()  # never the caller's array
                q[start : start + 4] /= norm
        return q

    def site_ids(self, sites: Sequence[str]) -> np.ndarray:
        """Ids of named sites; unknown names raise GeoTrackError listing the valid ones."""
        if isinstance(sites, str):
            sites = (sites,)
        unknown = [s for s in sites if s not in self.site_names]
        if unknown:
            raise GeoTrackError(
                f"unknown site name(s) {unknown}; the body model's sites are {self.site_names}"
            )
        return np.array([self.site_names.index(s) for s in sites], dtype=int)

    # -- kinematics -------------------------------------------------------------------
    def _forward(self, qpos) -> mujoco.MjData:
        d = self._data
        q = np.asarray(qpos, dtype=float)
        if self._forward_q is not None and np.array_equal(self._forward_q, q):
            return d  # the kinematics of this pose are already in d
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)  # needed by mj_jacBody / mj_jacSite
        self._forward_q = q.copy()
        return d

    def body_positions(self, qpos) -> np.ndarray:
        """Body frame origins (joint centres), shape (n_bodies, 3), metres, world frame,
        in the order of ``body_names``."""
        d = self._forward(self.check_qpos(qpos))
        return d.xpos[1:].copy()

    def body_poses(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        """World poses of all bodies including the world body (id 0).

        Returns
        -------
        xpos : ndarray of shape (nbody, 3), metres, world frame
        xmat : ndarray of shape (nbody, 3, 3), body-to-world rotations
        """
        d = self._forward(qpos)
        return d.xpos.copy(), d.xmat.reshape(-1, 3, 3).copy()

    def site_positions(self, qpos, sites: Sequence[str]) -> np.ndarray:
        """Positions of named sites, shape (k, 3), metres, world frame."""
        ids = self.site_ids(sites)
        d = self._forward(self.check_qpos(qpos))
        return d.site_xpos[ids].copy()

    def site_jacobians(self, qpos, sites: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Positions (k, 3) and Jacobians d p / d q̇ (k, 3, n_dofs) of named sites."""
        ids = self.site_ids(sites)
        d = self._forward(qpos)
        jac = np.zeros((len(ids), 3, self.nv))
        for i, s in enumerate(ids):
            mujoco.mj_jacSite(self.model, d, jac[i], None, int(s))
        return d.site_xpos[ids].copy(), jac[:, :, self.dof_indices]

    def body_jacobians(self, qpos) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-body poses and Jacobians of the body frame origins, tracked columns only.

        Returns
        -------
        xpos : ndarray of shape (nbody, 3), metres, world frame
        xmat : ndarray of shape (nbody, 3, 3), body-to-world rotations
        jacp : ndarray of shape (nbody, 3, n_dofs), translational Jacobian of the origin
        jacr : ndarray of shape (nbody, 3, n_dofs), rotational Jacobian (world frame)
        """
        d = self._forward(qpos)
        for b in range(1, self.model.nbody):
            mujoco.mj_jacBody(self.model, d, self._jacp[b], self._jacr[b], b)
        cols = self.dof_indices
        return (
            d.xpos.copy(),
            d.xmat.reshape(-1, 3, 3).copy(),
            self._jacp[:, :, cols],
            self._jacr[:, :, cols],
        )

    def point_jacobians(self, qpos, bodies, points) -> np.ndarray:
        """Jacobians of points fixed to bodies (eq. 3: ``ṗ = J q̇``).

        ``J = jacp_b − skew(p − xpos_b) jacr_b`` for a point p on body b.

        Parameters
        ----------
        qpos : ndarray of shape (nq,)
        bodies : ndarray of shape (N,), int
            Body id of each point (MuJoCo ids; 0 is the world body).
        points : ndarray of shape (N, 3), metres, world frame

        Returns
        -------
        ndarray of shape (N, 3, n_dofs), metres per unit of q̇
        """
        xpos, _, jacp, jacr = self.body_jacobians(qpos)
        b = np.asarray(bodies, dtype=int)
        r = np.asarray(points, dtype=float) - xpos[b]
        # skew(r) @ jacr = r × (each column of jacr)
        return jacp[b] - np.cross(r[:, :, None], jacr[b], axisa=1, axisb=1, axisc=1)

    def integrate(self, qpos, dq) -> np.ndarray:
        """``qpos ⊕ dq``: move along velocity ``dq`` for unit time (``mj_integratePos``),
        then clip limited hinge and slide joints to their range.

        Parameters
        ----------
        qpos : ndarray of shape (nq,)
        dq : ndarray of shape (n_dofs,) (tracked degrees of freedom) or (nv,)
        """
        dq = np.asarray(dq, dtype=float).reshape(-1)
        if dq.shape[0] == self.n_dofs:
            full = np.zeros(self.nv)
            full[self.dof_indices] = dq
        elif dq.shape[0] == self.nv:
            full = dq
        else:
            raise GeoTrackError(
                f"dq must have shape ({self.n_dofs},) (tracked dofs) or ({self.nv},) (nv); "
                f"got {dq.shape}"
            )
        q = np.array(qpos, dtype=float)
        mujoco.mj_integratePos(self.model, q, full, 1.0)
        return self.clip(q)

    @property
    def moving_bodies(self) -> np.ndarray:
        """(nbody,) bool, MuJoCo body ids: the bodies a tracked joint can move (a tracked
        joint on the body or an ancestor); the others stay where the first pose puts them."""
        if self._moving is None:
            m = self.model
            carriers = {int(m.jnt_bodyid[m.joint(j).id]) for j in self.tracked_joints}
            moving = np.zeros(m.nbody, bool)
            for b in range(1, m.nbody):
                a = b
                while a > 0 and a not in carriers:
                    a = int(m.body_parentid[a])
                moving[b] = a > 0
            self._moving = moving
        return self._moving

    def step_bounds(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``(lower, upper)``, each (n_dofs,), on a step ``dq`` from ``qpos`` that keep
        every limited tracked hinge and slide joint inside its range (−inf / inf for free
        coordinates); a joint outside its range may step back towards it."""
        lo = np.full(self.n_dofs, -np.inf)
        hi = np.full(self.n_dofs, np.inf)
        if len(self._bound_col):
            q = np.asarray(qpos, float)[self._limit_adr[self._bound_limit]]
            lo[self._bound_col] = np.minimum(self._limit_lo[self._bound_limit] - q, 0.0)
            hi[self._bound_col] = np.maximum(self._limit_hi[self._bound_limit] - q, 0.0)
        return lo, hi

    def clip(self, qpos) -> np.ndarray:
        """``qpos`` with limited hinge and slide joints clipped to their range."""
        q = np.array(qpos, dtype=float)
        if len(self._limit_adr):
            q[self._limit_adr] = np.clip(q[self._limit_adr], self._limit_lo, self._limit_hi)
        return q

    def difference(self, qpos_a, qpos_b) -> np.ndarray:
        """Velocity ``v`` (n_dofs,) with ``integrate(qpos_b, v) ≈ qpos_a`` (mj_differentiatePos)."""
        v = np.zeros(self.nv)
        mujoco.mj_differentiatePos(self.model, v, 1.0, np.asarray(qpos_b, float), qpos_a)
        return v[self.dof_indices]
