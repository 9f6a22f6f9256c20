"""Contacts that start and stop, found from the tracking alone (a planted foot).

A contact site (a heel, a toe) is a fixed point of eq. (8) while it rests on the ground
and free otherwise. Nobody tells the tracker when: :class:`ContactDetector` decides it
frame by frame from what the tracker has just estimated, with hysteresis, one site at a
time:

- **touch-down**: a free, armed site whose tracked speed is at most ``on_speed_m_s`` and
  (with a known ``ground`` plane) whose height above the ground is at most
  ``on_height_m`` is in contact from this frame on. It is fixed where the contact began:
  its tracked position, dropped onto the ground plane when there is one.
- **touch-down, the image test** (off by default, ``test_speed_m_s``): a free, armed site
  that passes a looser gate
  (``test_speed_m_s``, ``test_height_m``) but not the one above — the tracked foot
  reaches its stance a little high or a little fast — is tried: the frame is solved with
  it (and the other such sites of its body) fixed on the ground below its tracked
  position, and the contact is kept when the image residual of the foot's leg (the RMS
  over the points of its body and of its ancestors below the root: foot, shank, thigh)
  is at most ``on_residual_ratio`` times that of the frame without it. A site released
  by the lift-off test that stays slow and low (within ``on_speed_m_s`` and
  ``on_height_m``) is tried the same way, so that a lift-off the free solve invented
  (it moves a planted foot by 5-40 mm) is undone when the image prefers the contact.
  This costs one more solve per candidate foot and frame. It made up for a tracker that
  held the last pose as its prediction; with the constant-velocity prediction the
  thresholds alone did better (``ContactOptions.test_speed_m_s``).
- **lift-off**: in every frame the tracker also solves the frame without the contacts of
  each body in contact (a foot's heel and toe together); when that solution puts one of
  them more than ``off_height_m`` above the ground (without a ground: that far from its
  fixed point), the image shows the foot leaving, the site is released and the solution
  without it kept. This costs one more solve per body in contact per frame. (A cheaper
  cue, the one-step image pull of ``FrameDiagnostics.image_pull_px``, did not separate
  stance from lift-off on the walk scene's dev seeds: 0.3-1.1 px in stance, 0.6-1.7 px in
  the frames after lift-off. Nor did the leg's residual with and without the contacts:
  its ratio was 1.0-2.4 at the lift-offs found inside true stances and 1.0-4.1 at the
  true ones, seeds 0-1.)
- **where the contact is**: a planted site does not move, so each frame's solution without
  it (the lift-off test's) is one more measurement of where it rests. While the contact
  lasts its fixed point is the mean of its touch-down position and of these positions
  (dropped onto the ground), so that a foot that landed a little off where the image puts
  it is not held there for the whole stance (``refine_points``; with a known ``ground``
  only: without one, lift-off is judged by the distance from the fixed point, which must
  then stay where the contact began).
- **re-arming**: a released site may touch down by the thresholds again only after it
  has been seen away from the ground (higher than ``arm_height_m``, or faster than
  ``arm_speed_m_s``), so a foot that just lifted is not planted again at once; until
  then only the image test (when on) can plant it.

Speeds are in metres per second, from consecutive tracked frames and ``fps``.
Every decision is in each frame's diagnostics (``contacts``, the sites in contact) and
the log (one line per change).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from geotrack.errors import GeoTrackError
from geotrack.surfaces import FixedPoint, Plane, SiteConstraint

__all__ = ["ContactOptions", "ContactDetector"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ContactOptions:
    """Which sites may touch the ground, and the rule that decides when they do.

    Attributes
    ----------
    sites : tuple of str
        MJCF sites of the body model that make contacts (e.g. heels and toes).
    fps : float
        Frame rate of the video, frames per second (speeds are in m/s).
    ground : Plane or None
        The ground, world frame, its normal pointing up (away from the ground), when
        known; None: touch-down is decided from speed alone.
    on_speed_m_s, on_height_m : float
        Touch-down when the site is at most this fast and at most this high.
    off_height_m : float
        Lift-off when the frame solved without the site puts it this high above the
        ground (without a ground: this far from its fixed point).
    arm_speed_m_s, arm_height_m : float
        A released site may touch down again once seen faster / higher than this.
    weight : float
        Weight ``w_i`` (eq. 9) of each contact's fixed point.
    test_speed_m_s, test_height_m : float
        The image test's gate: an armed site at most this fast and this high (but not
        within the touch-down thresholds) is tried; ``test_speed_m_s=None`` (the
        default): no image test (the thresholds alone decide, and a released site waits
        to be re-armed). 0.3 m/s and 4 cm turn it on. It was made for a tracker that held
        the last pose as its prediction and reached each stance a little high; with the
        constant-velocity prediction the thresholds alone did better on the walk's dev
        seeds 0-9 (MPJPE median 10.1 against 11.7 mm, mean 13.2 against 18.1 mm, no run
        lost against one; recall median 0.95).
    on_residual_ratio : float
        The image test keeps a contact when the leg's residual with it is at most this
        times the residual without it.
    refine_points : bool
        With a ``ground``: move each fixed point to the mean of the site's positions in
        the frames solved without it while the contact lasts (False, or no ground: it
        stays where the contact began).
    """

    sites: tuple
    fps: float
    ground: Plane | None = None
    on_speed_m_s: float = 0.15
    on_height_m: float = 0.02
    off_height_m: float = 0.01
    arm_speed_m_s: float = 0.3
    arm_height_m: float = 0.03
    weight: float = 1.0
    test_speed_m_s: float | None = None
    test_height_m: float = 0.04
    on_residual_ratio: float = 1.03
    refine_points: bool = True

    def __post_init__(self):
        sites = (self.sites,) if isinstance(self.sites, str) else tuple(self.sites)
        if not sites or not all(isinstance(s, str) and s for s in sites):
            raise GeoTrackError(
                f"ContactOptions sites must be a non-empty sequence of site names; "
                f"got {self.sites!r}"
            )
        if len(set(sites)) != len(sites):
            raise GeoTrackError(f"ContactOptions sites must be distinct; got {list(sites)}")
        object.__setattr__(self, "sites", sites)
        if self.ground is not None and not isinstance(self.ground, Plane):
            raise GeoTrackError(
                f"ContactOptions ground must be a geotrack.Plane or None; "
                f"got {type(self.ground).__name__}"
            )
        for name in ("fps", "on_speed_m_s", "on_height_m", "off_height_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise GeoTrackError(f"ContactOptions.{name} must be a number > 0; got {v!r}")
        for name in ("arm_speed_m_s", "arm_height_m"):
            v = getattr(self, name)
            low = self.on_speed_m_s if name == "arm_speed_m_s" else self.on_height_m
            if isinstance(v, bool) or not (isinstance(v, int | float) and v >= low):
                raise GeoTrackError(
                    f"ContactOptions.{name} must be a number >= the touch-down threshold "
                    f"({low:g}) for the hysteresis to work; got {v!r}"
                )
        if self.test_speed_m_s is not None:
            for name, low in (
                ("test_speed_m_s", self.on_speed_m_s),
                ("test_height_m", self.on_height_m),
            ):
                v = getattr(self, name)
                if isinstance(v, bool) or not (isinstance(v, int | float) and v >= low):
                    raise GeoTrackError(
                        f"ContactOptions.{name} must be a number >= the touch-down threshold "
                        f"({low:g}), or test_speed_m_s=None for no image test; got {v!r}"
                    )
            v = self.on_residual_ratio
            if isinstance(v, bool) or not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise GeoTrackError(f"ContactOptions.on_residual_ratio must be > 0; got {v!r}")
        if not isinstance(self.refine_points, bool):
            raise GeoTrackError(
                f"ContactOptions.refine_points must be a bool; got {self.refine_points!r}"
            )
        # the weight is checked as any constraint's
        SiteConstraint(sites[0], FixedPoint(np.zeros(3)), self.weight)


class ContactDetector:
    """The per-site state machine of the module docstring (used by ``geotrack.Tracker``).

    ``constraints()`` are the fixed points of the sites in contact now; after each frame's
    solve the tracker calls ``lifted(index, free)`` with the positions of each body's held
    sites in the frame solved without them (sites to drop), then ``update(index,
    positions)`` (touch-downs)."""

    def __init__(self, options: ContactOptions):
        self.opt = options
        self.sites = options.sites
        self.points: dict[str, np.ndarray] = {}  # site -> fixed point, while in contact
        self.armed = dict.fromkeys(self.sites, True)
        self._last: np.ndarray | None = None  # site positions (k, 3) in the previous frame
        #: armed free sites within the test gate after :meth:`update`: site -> ground point
        self.candidates: dict[str, np.ndarray] = {}
        # site -> (sum, count) of its position measurements in the current contact, and
        # the point they gave (a point set elsewhere starts a new contact)
        self._seen: dict[str, tuple[np.ndarray, int]] = {}
        self._given: dict[str, np.ndarray] = {}

    @property
    def in_contact(self) -> tuple[str, ...]:
        return tuple(s for s in self.sites if s in self.points)

    def constraints(self) -> tuple[SiteConstraint, ...]:
        w = self.opt.weight
        return tuple(SiteConstraint(s, FixedPoint(self.points[s]), w) for s in self.in_contact)

    def lifted(self, index: int, free: dict) -> tuple[str, ...]:
        """Release the held sites that the frame solved without them (``free``: site ->
        position) puts more than ``off_height_m`` above the ground (without a ground:
        that far from their points); returns them."""
        o = self.opt
        gone = []
        for s, p in free.items():
            if s not in self.points:
                continue
            if o.ground is not None:
                rise = float(o.ground.signed_distance(p[None])[0])
            else:
                rise = float(np.linalg.norm(p - self.points[s]))
            if rise > o.off_height_m:
                gone.append(s)
        for s in gone:
            del self.points[s]
            self.armed[s] = False
            log.info("frame %d: %s lifts off", index, s)
        if o.refine_points and o.ground is not None:
            for s, p in free.items():
                if s in self.points:
                    self._measure(s, p)
        return tuple(gone)

    def _measure(self, s: str, p: np.ndarray) -> None:
        """One more position ``p`` of the planted site ``s``: its point becomes the mean of
        the contact's measurements (the touch-down position counts as the first)."""
        ground = self.opt.ground
        p = np.asarray(p, dtype=float)
        p = p - float(ground.signed_distance(p[None])[0]) * ground.normal
        point = self.points[s]
        if self._given.get(s) is not point:  # a new contact
            self._seen[s] = (np.array(point, dtype=float), 1)
        total, n = self._seen[s]
        self._seen[s] = (total + p, n + 1)
        self.points[s] = self._given[s] = (total + p) / (n + 1)

    def update(self, index: int, positions: np.ndarray) -> tuple[str, ...]:
        """Positions (k, 3) of :attr:`sites` at this frame's final pose: touch-downs and
        re-arming. Returns the sites that touched down (fixed from this frame on); the
        sites for the image test are left in :attr:`candidates` (site -> ground point)."""
        o = self.opt
        positions = np.asarray(positions, dtype=float)
        if self._last is None:
            # No speed in the first frame: with a ground plane a site on it at the given
            # first pose is in contact; without one nothing is decided yet.
            speed = np.full(len(self.sites), 0.0 if o.ground is not None else np.inf)
        else:
            speed = np.linalg.norm(positions - self._last, axis=1) * o.fps
        height = np.zeros(len(positions))
        if o.ground is not None:
            height = o.ground.signed_distance(positions)
        down = []
        self.candidates = {}
        for k, s in enumerate(self.sites):
            if s in self.points:
                continue
            p = positions[k]
            if o.ground is not None:
                p = p - height[k] * o.ground.normal  # onto the ground
            if not self.armed[s]:
                if height[k] > o.arm_height_m or speed[k] > o.arm_speed_m_s:
                    self.armed[s] = True
                elif (
                    o.test_speed_m_s is not None
                    and speed[k] <= o.on_speed_m_s
                    and abs(height[k]) <= o.on_height_m
                ):
                    self.candidates[s] = p
                continue
            if speed[k] <= o.on_speed_m_s and height[k] <= o.on_height_m:
                self.points[s] = p
                down.append(s)
                log.info("frame %d: %s touches down (%.0f mm high)", index, s, 1e3 * height[k])
            elif (
                o.test_speed_m_s is not None
                and speed[k] <= o.test_speed_m_s
                and height[k] <= o.test_height_m
            ):
                self.candidates[s] = p
        self._last = positions
        return tuple(down)
