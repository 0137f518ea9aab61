"""
C++ core of rtsceres: transforms, DH kinematics, geometric extraction, optimisation and ray casting.
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['AIM_MAX_HALVINGS', 'AIM_MAX_ITERATIONS', 'AIM_MAX_STEP', 'AIM_MIN_RANGE', 'AIM_RESIDUAL_FLOOR_ULPS', 'AIM_RESIDUAL_TOLERANCE', 'AIM_STEP_TOLERANCE', 'AimResult', 'COLLINEAR_TOLERANCE', 'CameraIntrinsics', 'Circle2D', 'Circle3D', 'DHJoint', 'EdmError', 'EncoderError', 'EncoderHarmonic', 'ExtractionResult', 'IDENTIFICATION_TOLERANCE', 'KinematicModel', 'LINE_ANGLE_TOLERANCE', 'LINE_DISTANCE_TOLERANCE', 'LineConstellation', 'MAX_CIRCLE_RESIDUAL_RATIO', 'MAX_SENSOR_ERROR_SLOPE', 'MIN_EDM_REFERENCE_SINE', 'OptimizeOptions', 'OptimizeResult', 'PlaneFit', 'Projection', 'RANK_TOLERANCE', 'RIGID_TOLERANCE', 'RayScene', 'Rx', 'Ry', 'Rz', 'Tx', 'Ty', 'Tz', 'UNDISTORT_TOLERANCE', 'accumulate_grey', 'available_pose_kernels', 'correct_normal_sign', 'dh_link', 'edm_frame_from_camera', 'edm_x_axis', 'euler_pose_to_matrix', 'euler_zyx_to_rotation', 'extract_protocol', 'fit_circle_2d', 'fit_circle_3d', 'fit_plane', 'group_positions', 'is_rigid', 'kabsch', 'line_constellation', 'matrix_to_euler_pose', 'optimize_points', 'oriented_circle_3d', 'pose_kernel', 'refinement_residuals', 'rigid_inverse', 'rotation_to_euler_zyx', 'set_pose_kernel', 'so3_exp', 'so3_log']
class DHJoint:
    """
    A revolute DH joint: gamma = control + gamma_offset, M = Tz(d) Rz(gamma) Tx(a) Rx(alpha) (eq. 2-8); metres and radians.
    """
    def __init__(self, d: typing.SupportsFloat | typing.SupportsIndex = 0.0, gamma_offset: typing.SupportsFloat | typing.SupportsIndex = 0.0, a: typing.SupportsFloat | typing.SupportsIndex = 0.0, alpha: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def link(self, control: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
        """
        The link matrix M_{i,i+1} at this control value (eq. 8).
        """
    @property
    def a(self) -> float:
        ...
    @a.setter
    def a(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def alpha(self) -> float:
        ...
    @alpha.setter
    def alpha(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def d(self) -> float:
        ...
    @d.setter
    def d(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def gamma_offset(self) -> float:
        ...
    @gamma_offset.setter
    def gamma_offset(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class CameraIntrinsics:
    """
    Pinhole intrinsics K = [[fu, skew, cu], [0, fv, cv], [0, 0, 1]] (eq. 63), pixels; pixel centres at integer coordinates; width, height 0 when unknown.
    """
    def __init__(self, fu: typing.SupportsFloat | typing.SupportsIndex, fv: typing.SupportsFloat | typing.SupportsIndex, cu: typing.SupportsFloat | typing.SupportsIndex, cv: typing.SupportsFloat | typing.SupportsIndex, skew: typing.SupportsFloat | typing.SupportsIndex = 0.0, width: typing.SupportsInt | typing.SupportsIndex = 0, height: typing.SupportsInt | typing.SupportsIndex = 0, distortion: typing.Any = None) -> None:
        """
        distortion: (k1, k2, p1, p2, k3) in OpenCV's order (radial k1, k2, k3; tangential p1, p2), default all zero (the pinhole).
        """
    def __repr__(self) -> str:
        ...
    def distort(self, x: typing.SupportsFloat | typing.SupportsIndex, y: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
        """
        Distorted normalised coordinates (x_d, y_d) of ideal ones (x, y) = (X / Z, Y / Z).
        """
    def pixel(self, point: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
        """
        Pixel (u, v) of a camera-frame point with z > 0: K [distort(x / z, y / z), 1].
        """
    def ray(self, u: typing.SupportsFloat | typing.SupportsIndex, v: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
        """
        Unit view-ray direction of pixel (u, v) in the camera frame (eq. 96).
        """
    def undistort(self, x_d: typing.SupportsFloat | typing.SupportsIndex, y_d: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
        """
        Ideal normalised coordinates (x, y) with distort(x, y) = (x_d, y_d), by damped Newton: |distort(x, y) - (x_d, y_d)| <= UNDISTORT_TOLERANCE on the one-to-one part of the lens's map; ValueError beyond it.
        """
    @property
    def K(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        The 3x3 matrix K.
        """
    @property
    def cu(self) -> float:
        ...
    @cu.setter
    def cu(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def cv(self) -> float:
        ...
    @cv.setter
    def cv(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def distortion(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Lens distortion (k1, k2, p1, p2, k3), OpenCV's order (a copy; assign all five to change it): x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2), y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y on normalised coordinates.
        """
    @distortion.setter
    def distortion(self, arg1: typing.Any) -> None:
        ...
    @property
    def fu(self) -> float:
        ...
    @fu.setter
    def fu(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def fv(self) -> float:
        ...
    @fv.setter
    def fv(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def height(self) -> int:
        ...
    @height.setter
    def height(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def principal_point(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def skew(self) -> float:
        ...
    @skew.setter
    def skew(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def width(self) -> int:
        ...
    @width.setter
    def width(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
class EncoderHarmonic:
    """
    One harmonic of an encoder error: cos_coefficient cos(h psi) + sin_coefficient sin(h psi) (rad), h = harmonic >= 1.
    """
    @staticmethod
    def from_amplitude_phase(harmonic: typing.SupportsInt | typing.SupportsIndex, amplitude: typing.SupportsFloat | typing.SupportsIndex, phase: typing.SupportsFloat | typing.SupportsIndex) -> EncoderHarmonic:
        """
        The harmonic amplitude sin(h psi + phase) (rad, rad).
        """
    def __init__(self, harmonic: typing.SupportsInt | typing.SupportsIndex, cos_coefficient: typing.SupportsFloat | typing.SupportsIndex = 0.0, sin_coefficient: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def amplitude(self) -> float:
        ...
    @property
    def cos_coefficient(self) -> float:
        ...
    @cos_coefficient.setter
    def cos_coefficient(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def harmonic(self) -> int:
        ...
    @harmonic.setter
    def harmonic(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def phase(self) -> float:
        """
        p of amplitude sin(h psi + p) (rad).
        """
    @property
    def sin_coefficient(self) -> float:
        ...
    @sin_coefficient.setter
    def sin_coefficient(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class EncoderError:
    """
    The reading error of an angle encoder as a function of the true control angle psi: reading = psi + e(psi), e(psi) = sum_h c_h cos(h psi) + s_h sin(h psi) (rad).
    """
    def __init__(self, harmonics: collections.abc.Sequence[EncoderHarmonic] = []) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def error(self, psi: typing.Any) -> typing.Any:
        """
        e(psi) (rad) at true angles psi (rad).
        """
    def reading(self, psi: typing.Any) -> typing.Any:
        """
        The readings psi + e(psi) of true angles.
        """
    def true_angle(self, reading: typing.Any) -> typing.Any:
        """
        The true angles of readings (Newton; exact to round-off).
        """
    @property
    def harmonics(self) -> list[EncoderHarmonic]:
        """
        The harmonics (a copy: assign a whole list to change them).
        """
    @harmonics.setter
    def harmonics(self, arg1: collections.abc.Sequence[EncoderHarmonic]) -> None:
        ...
    @property
    def is_zero(self) -> bool:
        ...
class EdmError:
    """
    The error of an EDM distance reading as a function of the true distance d (m): reading = d + e(d), e(d) = scale_ppm 1e-6 d + cyclic_cos cos(2 pi d / w) + cyclic_sin sin(2 pi d / w), w = cyclic_wavelength.
    """
    @staticmethod
    def from_amplitude_phase(scale_ppm: typing.SupportsFloat | typing.SupportsIndex, amplitude: typing.SupportsFloat | typing.SupportsIndex, wavelength: typing.SupportsFloat | typing.SupportsIndex, phase: typing.SupportsFloat | typing.SupportsIndex) -> EdmError:
        """
        The EDM error scale_ppm 1e-6 d + amplitude sin(2 pi d / wavelength + phase) (m).
        """
    def __init__(self, scale_ppm: typing.SupportsFloat | typing.SupportsIndex = 0.0, cyclic_wavelength: typing.SupportsFloat | typing.SupportsIndex = 0.0, cyclic_cos: typing.SupportsFloat | typing.SupportsIndex = 0.0, cyclic_sin: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def error(self, d: typing.Any) -> typing.Any:
        """
        e(d) (m) at true distances d (m).
        """
    def reading(self, d: typing.Any) -> typing.Any:
        """
        The readings d + e(d) of true distances.
        """
    def true_distance(self, reading: typing.Any) -> typing.Any:
        """
        The true distances of readings (Newton; exact to round-off).
        """
    @property
    def cyclic_cos(self) -> float:
        ...
    @cyclic_cos.setter
    def cyclic_cos(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def cyclic_sin(self) -> float:
        ...
    @cyclic_sin.setter
    def cyclic_sin(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def cyclic_wavelength(self) -> float:
        ...
    @cyclic_wavelength.setter
    def cyclic_wavelength(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def is_zero(self) -> bool:
        ...
    @property
    def scale_ppm(self) -> float:
        ...
    @scale_ppm.setter
    def scale_ppm(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class KinematicModel:
    """
    Base (6 DOF) + revolute DH joints + named tools (6 DOF each) + camera intrinsics: M_BT(phi, theta) = M_B M_12(phi) M_23(theta) M_T (eq. 9-10).
    """
    @staticmethod
    def spherical(camera: CameraIntrinsics = ...) -> KinematicModel:
        """
        The simplified model of eq. 84-88, M_BT = Rz(-phi) Rx(-theta) (eq. 91), tools 'edm' and 'cam'.
        """
    def __copy__(self) -> KinematicModel:
        ...
    def __deepcopy__(self, memo: dict) -> KinematicModel:
        ...
    def __init__(self, base: typing.Any, joints: collections.abc.Sequence[DHJoint], tools: dict, cameras: collections.abc.Mapping[str, CameraIntrinsics] = {}, encoders: collections.abc.Sequence[EncoderError] = [], edm: EdmError = ...) -> None:
        """
        encoders: the reading errors of the angle encoders, none or one per joint; edm: the error of EDM distance readings (rtsceres.EncoderError, rtsceres.EdmError; reading = true + error(true)).
        """
    def __repr__(self) -> str:
        ...
    def aim(self, target: typing.Any, tool: str = 'edm', face: typing.SupportsInt | typing.SupportsIndex = 1, critical_zenith: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> typing.Any:
        """
        Control angles that put target(s) on the EDM ray (the z axis of ``tool``): inverse kinematics.
        
        target: (3,) or (..., 3) points in the reference frame (m). face: 1 (face I) or 2 (face II).
        critical_zenith: when > 0 (rad), targets whose solution has zenith angle V < critical_zenith
        (the critical region of Sec. 5, where phi is ill-conditioned) raise ValueError.
        
        Returns AimResult(phi, theta, distance): floats for one target, arrays of shape (...) otherwise;
        ``edm_point(phi, theta, distance, tool)`` reproduces the target to round-off. With encoder and
        EDM errors in the model, phi, theta and distance are the readings the instrument shows when it
        points there (reading = true + error(true)); the ranges below are those of the true angles.
        
        Face convention (docs/design.md, "Conventions"): face II of (phi, theta) is
        (phi + pi, 2 pi - theta) mod 2 pi (Hz + 200 gon, V_II = 400 gon - V_I; the paper's phi - pi,
        -theta is the same pointing mod 2 pi);
        on an imperfect model the face II solution is the second branch of the equations, near that map.
        Ranges: phi in [0, 2 pi), theta in [0, 2 pi), with theta in (0, pi) for face I and (pi, 2 pi) for
        face II, except within the pole bands (a few collimation/index errors from the zenith or nadir),
        where the face is the branch of the solution that contains the horizontal face-I telescope
        (phi, theta) = (0, pi/2), continued over the sphere, and theta may lie just across 0 or pi.
        
        Method: closed-form start from the rotation-only problem (two circles on the unit sphere, the two
        intersections are the faces; exact for the spherical model, phi = atan2(E, N), theta = acos(H / r)),
        then Newton with analytic Jacobians on x_T . (p - o) = 0, y_T . (p - o) = 0 (scaled by
        1 / z_T . (p - o)), requiring z_T . (p - o) > 0, to round-off.
        
        Raises ValueError for a target inside the instrument's offset radius, one no control angles reach
        (near the zenith with a collimation error), one in the critical region (critical_zenith), on
        non-convergence, for NaN/Inf and wrong shapes: never a silent NaN.
        """
    def aim_pixel(self, target: typing.Any, u: typing.Any = None, v: typing.Any = None, face: typing.SupportsInt | typing.SupportsIndex = 1, tool: str = 'cam', critical_zenith: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> typing.Any:
        """
        Control angles that bring target(s) onto pixel (u, v) of camera ``tool``.
        
        target: (3,) or (..., 3) reference-frame points (m); u, v: pixels, broadcast with the targets'
        leading shape; each defaults to the principal point (cu, cv). The view ray is that of
        ``CameraIntrinsics.ray`` (K^-1 [u v 1], eq. 96, with the lens distortion removed); otherwise as
        ``aim`` (same faces, ranges, options and errors; phi, theta are control readings, distance is
        the geometric ray length). Returns AimResult(phi, theta, distance) with
        ``backproject(phi, theta, u, v, distance, tool)`` == target.
        """
    def backproject(self, phi: typing.Any, theta: typing.Any, u: typing.Any, v: typing.Any, d: typing.Any, tool: str = 'cam') -> numpy.typing.NDArray[numpy.float64]:
        """
        F_CAM (eq. 12, 96): the point at ray length d (m) from the camera centre on the view ray of pixel (u, v) (lens distortion removed), shape (..., 3).
        """
    def control_readings(self, phi: typing.Any, theta: typing.Any) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64]]:
        """
        The control readings psi + e(psi) of true control angles (the inverse of true_controls).
        """
    def copy(self) -> KinematicModel:
        ...
    def edm_point(self, phi: typing.Any, theta: typing.Any, d: typing.Any, tool: str = 'edm') -> numpy.typing.NDArray[numpy.float64]:
        """
        F_EDM (eq. 11, 74): the point at distance reading d (m) on the EDM ray, shape (..., 3); the model's EDM error is removed from d and its encoder errors from (phi, theta) first.
        """
    def flange_pose(self, phi: typing.Any, theta: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
        """
        Pose(s) of the last DH frame, M_B M_12(phi) M_23(theta) (eq. 9, the chain without a tool), shape (..., 4, 4) for phi, theta broadcast together.
        """
    def point_control_jacobian(self, tool: str, phi: typing.Any, theta: typing.Any, local: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
        """
        d x / d(phi, theta) of the reference-frame points x of tool-frame points `local` (..., 3), shape (..., 3, 2): column k is z_k x (x - o_k) for the axis z_k and origin o_k of joint k.
        """
    def project(self, phi: typing.Any, theta: typing.Any, points: typing.Any, tool: str = 'cam') -> typing.Any:
        """
        Pixels of 3D points seen by camera ``tool`` at control pose(s) (phi, theta): the inverse of
        ``backproject``.
        
        phi, theta and points (..., 3) broadcast together. Returns Projection(u, v, distance, depth,
        in_front, visible), arrays of the broadcast shape (Python scalars for one point):
        - u, v: pixel coordinates K [distort(l_x / l_z, l_y / l_z), 1] of the point l in the camera
          frame (OpenCV's projection; phi, theta are control readings); NaN exactly where
          in_front is False (behind the camera or in its centre plane), never projected through the
          camera centre;
        - distance: |l|, the ray length from the camera centre, so that
          backproject(phi, theta, u, v, distance) == point;
        - depth: l_z (m), along the principal ray;
        - in_front: l_z > 0;
        - visible: in front and inside the image [-0.5, W - 0.5] x [-0.5, H - 0.5] (pixel centres at
          integers) when the camera's width and height are known, otherwise equal to in_front.
        """
    def set_tool(self, name: str, T: typing.Any) -> None:
        """
        Add or replace the tool transform `name`.
        """
    def tool_point(self, tool: str, phi: typing.Any, theta: typing.Any, local: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
        """
        Reference-frame points of tool-frame points `local` (..., 3) at (phi, theta) (eq. 11).
        """
    def tool_pose(self, tool: str, phi: typing.Any, theta: typing.Any, out: typing.Any = None, threads: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.typing.NDArray[numpy.float64]:
        """
        Pose(s) of `tool` in the reference frame (eq. 10), shape (..., 4, 4) for phi, theta broadcast together; `out` (optional) is a float64 array of that shape to write them to. Batches of at least 65,536 poses are split over `threads` threads (<= 0: one per hardware thread); the poses are the same bit for bit whatever the thread count. The GIL is released for batches of 1,024 poses and more.
        """
    def true_controls(self, phi: typing.Any, theta: typing.Any) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64]]:
        """
        The true control angles (psi_phi, psi_theta) of control readings (phi, theta): reading = psi + e(psi) inverted per encoder; the readings themselves without encoder errors.
        """
    @property
    def base(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Base transform M_B (4x4), the pose of frame 1 in the reference frame.
        """
    @base.setter
    def base(self, arg1: typing.Any) -> None:
        ...
    @property
    def cameras(self) -> dict[str, CameraIntrinsics]:
        """
        Camera intrinsics by tool name (a copy).
        """
    @cameras.setter
    def cameras(self, arg1: collections.abc.Mapping[str, CameraIntrinsics]) -> None:
        ...
    @property
    def dof(self) -> int:
        """
        Number of joints.
        """
    @property
    def edm(self) -> EdmError:
        """
        The error of EDM distance readings (a copy).
        """
    @edm.setter
    def edm(self, arg1: EdmError) -> None:
        ...
    @property
    def encoders(self) -> list[EncoderError]:
        """
        Encoder reading errors, none or one per joint (a copy: assign a whole list).
        """
    @encoders.setter
    def encoders(self, arg1: collections.abc.Sequence[EncoderError]) -> None:
        ...
    @property
    def joints(self) -> list[DHJoint]:
        """
        The DH joints (a copy: assign a whole list to change them).
        """
    @joints.setter
    def joints(self, arg1: collections.abc.Sequence[DHJoint]) -> None:
        ...
    @property
    def tools(self) -> dict:
        """
        Tool transforms M_T by name (a copy: assign a whole dict, or use set_tool).
        """
    @tools.setter
    def tools(self, arg1: dict) -> None:
        ...
class PlaneFit:
    """
    Least-squares plane (eq. 13-21): centroid x̄ (eq. 14), unit normal n = b3, proper rotation basis B = [b1 b2 b3] (eq. 20-21; columns), normalisation k (eq. 19) and the RMS point-to-plane distance.
    """
    def __repr__(self) -> str:
        ...
    @property
    def basis(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        B = [b1 b2 b3] as columns, det B = +1, b3 = normal (eq. 20-21), shape (3, 3).
        """
    @property
    def centroid(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Centre of mass x̄ (eq. 14), shape (3,).
        """
    @property
    def normal(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Unit normal n = b3, up to sign (eq. 13, 21), shape (3,).
        """
    @property
    def rms_distance(self) -> float:
        """
        RMS distance of the points to the plane.
        """
    @property
    def scale(self) -> float:
        """
        k = max |a_ij| of the centred points (eq. 19).
        """
class Circle2D:
    """
    Circle (u - c1)^2 + (v - c2)^2 = r^2 in the plane (eq. 22).
    """
    def __repr__(self) -> str:
        ...
    @property
    def center(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Centre [c1, c2], shape (2,).
        """
    @property
    def radius(self) -> float:
        """
        Radius r.
        """
class Circle3D:
    """
    Circular feature {c, r} (eq. 30) with the unit normal of its plane and the RMS 3D distance of the fitted points to the circle.
    """
    def __repr__(self) -> str:
        ...
    @property
    def center(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Centre c = B [c1, c2, 0]^T + x̄ (eq. 30), shape (3,).
        """
    @property
    def normal(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Unit normal of the circle plane, shape (3,).
        """
    @property
    def radius(self) -> float:
        """
        Radius r (eq. 30).
        """
    @property
    def rms_residual(self) -> float:
        """
        RMS 3D distance of the points to the circle (large for a non-circular trajectory).
        """
class LineConstellation:
    """
    Constellation of L0(s) = q0 + s d0 and L1(t) = q1 + t d1 (eq. 33-42): relation, closest-point parameters s, t, closest points and distance.
    """
    def __repr__(self) -> str:
        ...
    @property
    def closest_on_first(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        q_s = L0(s) (eq. 42), shape (3,).
        """
    @property
    def closest_on_second(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        q_t = L1(t) (eq. 42), shape (3,).
        """
    @property
    def distance(self) -> float:
        """
        Minimum distance |q_s - q_t| of the lines.
        """
    @property
    def relation(self) -> str:
        """
        'skew', 'intersecting', 'parallel' or 'identical'.
        """
    @property
    def s(self) -> float:
        """
        Parameter of the closest point on L0 (eq. 41).
        """
    @property
    def t(self) -> float:
        """
        Parameter of the closest point on L1 (eq. 41).
        """
class ExtractionResult:
    """
    An extracted KinematicModel with the circle features and the line constellation it was built from (Sec. 3.1).
    """
    def __repr__(self) -> str:
        ...
    @property
    def circle1(self) -> Circle3D:
        """
        Joint-1 circle feature (eq. 30-32).
        """
    @property
    def circle2(self) -> Circle3D:
        """
        Joint-2 circle feature (eq. 30-32).
        """
    @property
    def constellation(self) -> LineConstellation:
        """
        Constellation of the two joint axes (eq. 33-42).
        """
    @property
    def model(self) -> KinematicModel:
        ...
class AimResult(tuple):
    """
    Result of KinematicModel.aim / aim_pixel: control angles phi, theta (rad) and the ray length distance (m).
    """
    __match_args__: typing.ClassVar[tuple] = ('phi', 'theta', 'distance')
    __slots__: typing.ClassVar[tuple] = tuple()
    _field_defaults: typing.ClassVar[dict] = {}
    _fields: typing.ClassVar[tuple] = ('phi', 'theta', 'distance')
    @staticmethod
    def __new__(_cls, phi, theta, distance):
        """
        Create new instance of AimResult(phi, theta, distance)
        """
    @classmethod
    def _make(cls, iterable):
        """
        Make a new AimResult object from a sequence or iterable
        """
    def __getnewargs__(self):
        """
        Return self as a plain tuple.  Used by copy and pickle.
        """
    def __repr__(self):
        """
        Return a nicely formatted representation string
        """
    def _asdict(self):
        """
        Return a new dict which maps field names to their values.
        """
    def _replace(self, **kwds):
        """
        Return a new AimResult object replacing specified fields with new values
        """
class Projection(tuple):
    """
    Result of KinematicModel.project: pixels u, v (NaN where not in_front), ray length distance (m), depth along the principal ray (m), in_front and visible flags.
    """
    __match_args__: typing.ClassVar[tuple] = ('u', 'v', 'distance', 'depth', 'in_front', 'visible')
    __slots__: typing.ClassVar[tuple] = tuple()
    _field_defaults: typing.ClassVar[dict] = {}
    _fields: typing.ClassVar[tuple] = ('u', 'v', 'distance', 'depth', 'in_front', 'visible')
    @staticmethod
    def __new__(_cls, u, v, distance, depth, in_front, visible):
        """
        Create new instance of Projection(u, v, distance, depth, in_front, visible)
        """
    @classmethod
    def _make(cls, iterable):
        """
        Make a new Projection object from a sequence or iterable
        """
    def __getnewargs__(self):
        """
        Return self as a plain tuple.  Used by copy and pickle.
        """
    def __repr__(self):
        """
        Return a nicely formatted representation string
        """
    def _asdict(self):
        """
        Return a new dict which maps field names to their values.
        """
    def _replace(self, **kwds):
        """
        Return a new Projection object replacing specified fields with new values
        """
class OptimizeOptions:
    """
    Options of the refinement (optimize_points, rtsceres.optimize): OptimizeOptions(**fields), every field with its default from the C++ core. Enum fields are strings.
    """
    def __copy__(self) -> OptimizeOptions:
        ...
    def __deepcopy__(self, memo: dict) -> OptimizeOptions:
        ...
    def __init__(self, **kwargs) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def copy(self) -> OptimizeOptions:
        ...
    def replace(self, **kwargs) -> OptimizeOptions:
        """
        A copy with the given fields changed, e.g. options.replace(gauge='free'); TypeError for unknown names.
        """
    @property
    def callback(self) -> typing.Any:
        """
        Called as callback(iteration, cost) after every iteration (0 = the start); return False to stop (termination USER_SUCCESS); an exception raised in it aborts the solve and propagates. None: no callback.
        """
    @callback.setter
    def callback(self, arg1: typing.Any) -> None:
        ...
    @property
    def compute_covariance(self) -> bool:
        """
        Compute standard deviations (gauge 'fixed' only).
        """
    @compute_covariance.setter
    def compute_covariance(self, arg0: bool) -> None:
        ...
    @property
    def constant(self) -> list[str]:
        """
        Parameters or groups held at their start values, e.g. ['tool.cam.translation', 'base.tz', 'joint1'] (Euler names like 'base.alpha' with rotations='euler').
        """
    @constant.setter
    def constant(self, arg0: collections.abc.Sequence[str]) -> None:
        ...
    @property
    def covariance(self) -> str:
        """
        'qr' (from the QR of the Jacobian at the solution) or 'ceres' (ceres::Covariance, DENSE_SVD).
        """
    @covariance.setter
    def covariance(self, arg1: str) -> None:
        ...
    @property
    def derivatives(self) -> str:
        """
        'analytic' Jacobians or Ceres's 'automatic' differentiation of the same residuals.
        """
    @derivatives.setter
    def derivatives(self, arg1: str) -> None:
        ...
    @property
    def distortion_bound(self) -> float:
        """
        Bound on each lens distortion coefficient (k1, k2, k3, p1, p2).
        """
    @distortion_bound.setter
    def distortion_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def edm_cyclic_bound(self) -> float:
        """
        Bound on each cyclic coefficient, m.
        """
    @edm_cyclic_bound.setter
    def edm_cyclic_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def edm_cyclic_wavelength(self) -> float:
        """
        Unit length (m) of the EDM's cyclic error, which makes its coefficients candidates (0: the start model's, if it has one).
        """
    @edm_cyclic_wavelength.setter
    def edm_cyclic_wavelength(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def edm_scale_bound(self) -> float:
        """
        Bound on the EDM scale, ppm.
        """
    @edm_scale_bound.setter
    def edm_scale_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def encoder_bound(self) -> float:
        """
        Bound on each encoder coefficient, rad.
        """
    @encoder_bound.setter
    def encoder_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def encoder_harmonics(self) -> int:
        """
        Encoder harmonics 1..encoder_harmonics are candidates on every axis, besides the start model's (0: only those).
        """
    @encoder_harmonics.setter
    def encoder_harmonics(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def function_tolerance(self) -> float:
        """
        Ceres's relative cost-change convergence test.
        """
    @function_tolerance.setter
    def function_tolerance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def gauge(self) -> str:
        """
        'fixed' (the identifiable parameters, with standard deviations) or 'free' (all 26 of eq. 99).
        """
    @gauge.setter
    def gauge(self, arg1: str) -> None:
        ...
    @property
    def gradient_tolerance(self) -> float:
        """
        Ceres's gradient convergence test.
        """
    @gradient_tolerance.setter
    def gradient_tolerance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def loss(self) -> str:
        """
        'none', 'huber' or 'cauchy' on each point's squared error (with a loss every point is its own residual block).
        """
    @loss.setter
    def loss(self, arg1: str) -> None:
        ...
    @property
    def loss_scale(self) -> float:
        """
        Scale of the robust loss, m (weighted residual): errors below it count quadratically.
        """
    @loss_scale.setter
    def loss_scale(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_iterations(self) -> int:
        """
        Levenberg-Marquardt iterations allowed (0: evaluate the start).
        """
    @max_iterations.setter
    def max_iterations(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def num_threads(self) -> int:
        """
        Threads for Ceres's residual and Jacobian evaluation.
        """
    @num_threads.setter
    def num_threads(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def parameter_tolerance(self) -> float:
        """
        Ceres's relative step-size convergence test.
        """
    @parameter_tolerance.setter
    def parameter_tolerance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def position_covariances(self) -> list:
        """
        Generalised least squares: one (3k, 3k) covariance (m^2) per control position, in the order of group_positions (first appearance among the points of positive weight, its k points in order); the position's residuals are whitened by it and the standard deviations are the a-priori ones. Needs loss 'none'. Empty (or None): ordinary least squares. rtsceres.position_covariances builds them from a NoiseModel.
        """
    @position_covariances.setter
    def position_covariances(self, arg1: typing.Any) -> None:
        ...
    @property
    def rotation_bound(self) -> float:
        """
        The paper's bound (rad) on the free DH gamma_offset, alpha and, with rotations='euler', the Euler angles; manifold rotations are unbounded.
        """
    @rotation_bound.setter
    def rotation_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def rotations(self) -> str:
        """
        'manifold' (R = R_0 Exp(omega): no gimbal lock, unbounded) or 'euler' (the paper's ZYX angles, bounded by rotation_bound).
        """
    @rotations.setter
    def rotations(self, arg1: str) -> None:
        ...
    @property
    def sensors(self) -> str:
        """
        Sensor terms estimated besides the geometry (lens distortion of cameras seen through pixels, encoder harmonics, EDM scale and cyclic error): 'identified' (every candidate the observations identify; see result.identification), 'all', or 'none' (the paper's rigid model).
        """
    @sensors.setter
    def sensors(self, arg1: str) -> None:
        ...
    @property
    def tool_weights(self) -> dict[str, float]:
        """
        {tool: weight} multiplying each point's weight; missing tools weigh 1 (assign a whole dict).
        """
    @tool_weights.setter
    def tool_weights(self, arg0: collections.abc.Mapping[str, typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
    @property
    def translation_bound(self) -> float:
        """
        The paper's bound |t| <= translation_bound (m) on the free base and tool translations and DH d, a; inf for none.
        """
    @translation_bound.setter
    def translation_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def verbose(self) -> bool:
        """
        Print Ceres's per-iteration log and a summary to stdout.
        """
    @verbose.setter
    def verbose(self, arg0: bool) -> None:
        ...
class OptimizeResult:
    """
    Result of optimize_points / rtsceres.optimize.
    """
    def __repr__(self) -> str:
        ...
    @property
    def condition(self) -> float:
        """
        Largest / smallest singular value of the Jacobian (solver coordinates; inf if singular).
        """
    @property
    def final_cost(self) -> float:
        """
        1/2 sum of squared residuals at the solution.
        """
    @property
    def held(self) -> list[str]:
        """
        What was held constant (gauge, `constant`, sensor terms the observations do not identify).
        """
    @property
    def identification(self) -> list:
        """
        One dict per candidate sensor parameter (name, estimated, independence, reason): whether the observations identify it (independence = sine of the angle of its Jacobian column to the span of the others, at the start; >= IDENTIFICATION_TOLERANCE to be estimated). Its standard deviation is in standard_deviations under the same name.
        """
    @property
    def initial_cost(self) -> float:
        """
        1/2 sum of squared residuals at the start.
        """
    @property
    def iterations(self) -> int:
        """
        Minimizer iterations after the start.
        """
    @property
    def message(self) -> str:
        """
        Ceres's explanation of the termination.
        """
    @property
    def model(self) -> KinematicModel:
        """
        The optimised KinematicModel (a copy; assign a whole model to replace it, e.g. to alias a tool).
        """
    @model.setter
    def model(self, arg1: KinematicModel) -> None:
        ...
    @property
    def notes(self) -> list[str]:
        """
        Remarks, e.g. why there are no standard deviations.
        """
    @property
    def num_parameters(self) -> int:
        """
        Free parameters seen by the solver.
        """
    @property
    def num_points(self) -> int:
        """
        Points with weight > 0.
        """
    @property
    def num_positions(self) -> int:
        """
        Distinct control positions.
        """
    @property
    def num_residuals(self) -> int:
        """
        3 per point.
        """
    @property
    def parameter_names(self) -> list[str]:
        """
        Names of `parameters` (eq. 99 order): base.alpha .. base.tz, joint1.d, joint1.gamma_offset, joint1.a, joint1.alpha, ..., tool.<name>.alpha .. tool.<name>.tz.
        """
    @property
    def parameters(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        The parameters of eq. 99 in table form (rotations as ZYX Euler angles, like the paper's Tables 6-7).
        """
    @property
    def rank(self) -> int:
        """
        Numerical rank of the Jacobian at the solution (relative tolerance RANK_TOLERANCE).
        """
    @property
    def singular_values(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Singular values of the Jacobian, decreasing.
        """
    @property
    def solve_time_s(self) -> float:
        """
        Wall time of ceres::Solve, s.
        """
    @property
    def standard_deviations(self) -> typing.Any:
        """
        Standard deviations of `parameters` (0 for held ones), or None (gauge 'free', rank deficient, no redundancy; see `notes`).
        """
    @property
    def termination(self) -> str:
        """
        CONVERGENCE, NO_CONVERGENCE, USER_SUCCESS, FAILURE, ...
        """
    @property
    def time_s(self) -> float:
        """
        Wall time of the whole call, s.
        """
    @property
    def variance_factor(self) -> float:
        """
        2 final_cost / (num_residuals - num_parameters): the estimated variance of a residual; ~1 when position_covariances describe the noise (less where directions without noise are floored).
        """
class RayScene:
    """
    An immutable scene of triangle meshes for ray casting (Intel Embree, single precision, with every hit refined in double precision on its triangle). `meshes`: a sequence of (vertices (V, 3) float, triangles (T, 3) int) pairs, or (vertices, triangles, uv (V, 2) or None) triples with texture coordinates, in the reference frame (m); mesh i is geometry id i.
    """
    def __init__(self, meshes: collections.abc.Sequence, build_quality: str = 'high') -> None:
        """
        build_quality: 'high' (the default: a scene cast against many times), 'medium' (Embree's default; with the robust triangles of this scene Embree builds the same BVH for both) or 'low' (a quick build of a slower BVH: a scene that changes every frame). The hits are the same whichever is chosen.
        """
    def cast(self, origins: typing.Any, directions: typing.Any, threads: typing.SupportsInt | typing.SupportsIndex = 0, out: typing.Any = None) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.int32], numpy.typing.NDArray[numpy.int32], numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64]]:
        """
        First hits of rays from `origins` along `directions` (both (N, 3); directions of any non-zero length). Returns (distance (N,) m along the unit direction, +inf for a miss; geometry (N,) int32 mesh index, -1 for a miss; primitive (N,) int32 triangle index, -1 for a miss; barycentric (N, 2) (b1, b2) with x = (1 - b1 - b2) v0 + b1 v1 + b2 v2; cosine (N,) |cos| of the incidence angle). Embree traverses in single precision; each hit is recomputed in double precision on its triangle (Moller-Trumbore), so origin + distance * unit direction lies on the surface to round-off. `threads` <= 0: one per hardware thread. `out`: the five arrays to write into instead of new ones (e.g. those a previous cast of as many rays returned: nothing allocated), each writeable, C-contiguous, of the dtype and shape above, sharing no memory with the rays or each other; they are returned. The GIL is released while casting.
        """
    def cast_camera(self, model: KinematicModel, phi: typing.SupportsFloat | typing.SupportsIndex, theta: typing.SupportsFloat | typing.SupportsIndex, tool: str, width: typing.SupportsInt | typing.SupportsIndex, height: typing.SupportsInt | typing.SupportsIndex, du: typing.SupportsFloat | typing.SupportsIndex = 0.0, dv: typing.SupportsFloat | typing.SupportsIndex = 0.0, normals: bool = False, threads: typing.SupportsInt | typing.SupportsIndex = 0) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.int32], numpy.typing.NDArray[numpy.int32], numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64], typing.Any, numpy.typing.NDArray[numpy.float64]]:
        """
        First hits of the view rays of camera `tool` of the 2-joint `model` at control readings (phi, theta) (rad), one per pixel of a width x height image, through pixel (column + du, row + dv): from the camera centre along the ray of backproject (eq. 12, 96; lens distortion removed), made in C++ while they are cast. Returns, each (height, width, ...): distance (m, +inf for a miss), geometry (int32, -1), primitive (int32, -1), barycentric (.., 2), cosine (|cos| of the incidence angle), texture (.., 2) the mesh's (s, t) at the hit (NaN for a miss or a mesh without uv), normal (.., 3) the unit triangle normal facing the camera if `normals` else None, axial (cosine of the ray to the principal axis: depth = distance * axial). The GIL is released while casting.
        """
    def depth_image(self, model: KinematicModel, phi: typing.SupportsFloat | typing.SupportsIndex, theta: typing.SupportsFloat | typing.SupportsIndex, tool: str, width: typing.SupportsInt | typing.SupportsIndex, height: typing.SupportsInt | typing.SupportsIndex, du: typing.SupportsFloat | typing.SupportsIndex = 0.0, dv: typing.SupportsFloat | typing.SupportsIndex = 0.0, threads: typing.SupportsInt | typing.SupportsIndex = 0, out: typing.Any = None, geometry_out: typing.Any = None, geometry: bool = False) -> tuple:
        """
        Depth only: (depth (height, width) m along the principal axis, +inf for a miss; geometry (height, width) int32 mesh index, -1 for a miss, if `geometry` or `geometry_out` else None) of the view rays of cast_camera, traced in packets of 4 x 4 pixels. `out` / `geometry_out`: float64 / int32 arrays of shape (height, width) to write into (no allocation). The depth is Embree's single-precision hit distance (relative error ~1e-6): for images; cast_camera refines every hit in double precision. The GIL is released while casting.
        """
    def render_grey(self, model: KinematicModel, phi: typing.SupportsFloat | typing.SupportsIndex, theta: typing.SupportsFloat | typing.SupportsIndex, tool: str, width: typing.SupportsInt | typing.SupportsIndex, height: typing.SupportsInt | typing.SupportsIndex, offsets: typing.Any, surfaces: typing.Any, background: typing.SupportsFloat | typing.SupportsIndex, lighting: typing.Any = None, scale: typing.SupportsFloat | typing.SupportsIndex = 1.0, threads: typing.SupportsInt | typing.SupportsIndex = 0) -> tuple:
        """
        The grey image of camera `tool` (as cast_camera) with one ray per pixel and row (du, dv) of `offsets` (S, 2): clip(scale x the sum over the samples of what each ray shows, 0, 1), shaded as accumulate_grey does (`surfaces` one per mesh, `background`, `lighting` in its forms). Returns (image, distance, depth, hit), each (height, width): distance and depth at the pixel centres refined in double precision as cast_camera's (the same to double round-off), hit the mesh index (-1 for a miss). The rays are traced in 4 x 4 pixel tiles, packets of Embree's native width, and only what the shading needs is kept of each hit; a sample at offset (0, 0) is the refined pixel-centre cast, the other samples keep Embree's single-precision hits (relative error of their texture coordinates and distances below 1e-5). The GIL is released while rendering.
        """
    def scan_edm(self, model: KinematicModel, tool: str, phi: typing.Any, theta: typing.Any, reflectivity: typing.Any, packets_along_rows: bool = False, threads: typing.SupportsInt | typing.SupportsIndex = 0) -> tuple:
        """
        The EDM ray of `tool` of the 2-joint `model` cast at every pointing of a grid of control readings (phi, theta) (rad, two arrays of one shape (rows, cols)): from the tool pose's translation t along its z axis (edm_point's line t + d z, eq. 11), made in C++ while they are cast, in packets of neighbouring pointings along the rows if `packets_along_rows` (e.g. azimuth steps of a grid whose rows step in phi) or along the columns. `reflectivity`: one value in [0, 1] per mesh. Returns (distance (rows, cols) m, the true distance from t along z, +inf for a miss; geometry (rows, cols) int32 mesh index, -1 for a miss; intensity (rows, cols) reflectivity x |cos| of the incidence angle, 0 for a miss; points (rows, cols, 3) t + distance z, NaN for a miss). The hits are refined in double precision as `cast` refines them. The GIL is released while casting.
        """
    @property
    def mesh_count(self) -> int:
        ...
    @property
    def triangle_count(self) -> int:
        ...
def Rx(alpha: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotation about x (eq. 5), 4x4.
    """
def Ry(beta: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotation about y (eq. 89), 4x4.
    """
def Rz(gamma: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotation about z (eq. 7), 4x4.
    """
def Tx(a: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Translation by a along x (eq. 4), 4x4.
    """
def Ty(b: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Translation by b along y, 4x4.
    """
def Tz(d: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Translation by d along z (eq. 6), 4x4.
    """
def accumulate_grey(out: typing.Any, hit: typing.Any, texture: typing.Any, normal: typing.Any, cosine: typing.Any, distance: typing.Any, surfaces: list, background: typing.SupportsFloat | typing.SupportsIndex, lighting: typing.Any = None) -> None:
    """
    out += what each pixel shows, grey: `background` where hit is -1, else the albedo x texture of surfaces[hit], times the irradiance of `lighting` if given (the background is not lit). out: float64 (S) C-ordered, written in place; hit int32 (S); texture (S + (2,)), normal (S + (3,)), cosine and distance (S) float64 as cast_camera returns them, None where nothing needs them. surfaces: one tuple per surface, ("uniform", albedo), ("image", albedo, texels float64 (H, W)) (bilinear between texel centres, clamped) or ("checker", albedo, columns, rows, dark, light). lighting: (ambient, sun, (sx, sy, sz) unit towards the sun, headlight, headlight_distance or None). The same operations as the numpy shading, so both agree to round-off. The GIL is released while shading.
    """
def available_pose_kernels() -> list[str]:
    """
    Instruction-set variants of the batched tool_pose kernel this build has and this CPU runs, worst to best (from 'generic', 'avx2', 'avx512').
    """
def correct_normal_sign(normal: typing.Any, center: typing.Any, x1: typing.Any, x2: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    sign(((x1 - c) x (x2 - c))^T n) n (eq. 31-32): the normal about which the rotation from x1 to x2 is positive. x1, x2 at increasing control values less than pi apart (footnote 6); ValueError if they are coincident, opposite or at the centre.
    """
def dh_link(d: typing.SupportsFloat | typing.SupportsIndex, gamma: typing.SupportsFloat | typing.SupportsIndex, a: typing.SupportsFloat | typing.SupportsIndex, alpha: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    DH link matrix Tz(d) Rz(gamma) Tx(a) Rx(alpha) (eq. 8), 4x4.
    """
def edm_frame_from_camera(edm: typing.Any, cam: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    The EDM pose `edm` (4x4) with its roll about the ray fixed by eq. 79: its origin and z, x = edm_x_axis of the x axis of the camera pose `cam`, y = z x x.
    """
def edm_x_axis(camera_x: typing.Any, z: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    x_EDM of eq. 79, shape (...): the camera x axis projected onto the plane normal to the unit EDM ray z, x - (x^T z) z, normalised. ValueError where the camera x axis is within MIN_EDM_REFERENCE_SINE of the ray.
    """
def euler_pose_to_matrix(pose: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    4x4 rigid transform of (alpha, beta, gamma, tx, ty, tz) as in Tables 2 and 7.
    """
def euler_zyx_to_rotation(alpha: typing.SupportsFloat | typing.SupportsIndex, beta: typing.SupportsFloat | typing.SupportsIndex, gamma: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    R = Rz(gamma) Ry(beta) Rx(alpha) (eq. 83), 3x3.
    """
def extract_protocol(joint1_controls: typing.Any, joint1_edm: typing.Any, joint1_cam: typing.Any, joint2_controls: typing.Any, joint2_edm: typing.Any, joint2_cam: typing.Any, edm_distances: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], pixels: typing.Any, cam_distance: typing.SupportsFloat | typing.SupportsIndex, camera: CameraIntrinsics, camera_axes: str = 'exact', edm_tool: str = 'edm', cam_tool: str = 'cam') -> ExtractionResult:
    """
    Geometric extraction of Sec. 3.1 from the two joint sweeps. controls (N, 2) as (phi, theta) in recording order; EDM points (N, De, 3) at edm_distances; camera points (N, Dp, 3) at pixels (Dp, 2) and ray length cam_distance. camera_axes 'exact' uses the intrinsics (exact to round-off), 'paper' the fixed ray length of eq. 68-72 (camera axes tilted by ~1/(2f) rad).
    """
def fit_circle_2d(points: typing.Any) -> Circle2D:
    """
    Algebraic circle fit to points of shape (N, 2), N >= 3: the linear system eq. 23-26 solved by SVD / pseudo-inverse (eq. 27-29), on centred and normalised points; r from eq. 30. ValueError for coincident or collinear points.
    """
def fit_circle_3d(points: typing.Any) -> Circle3D:
    """
    Circular feature of points of shape (N, 3), N >= 3: plane fit (eq. 13-20), projection with P_c = [b1^T; b2^T] (eq. 21), 2D circle fit (eq. 22-29), c = B [c1, c2, 0]^T + x̄ (eq. 30). The normal's sign is arbitrary; see oriented_circle_3d.
    """
def fit_plane(points: typing.Any) -> PlaneFit:
    """
    Least-squares plane through points of shape (N, 3), N >= 3, by SVD of the centred points normalised by k = max |a_ij| (eq. 13-21); basis B = U diag(1, 1, det U) is a proper rotation with b3 = normal. ValueError for coincident or collinear points.
    """
def group_positions(phi: typing.Any, theta: typing.Any, weights: typing.Any = None) -> list:
    """
    The control positions of points at (phi[i], theta[i]): for each distinct (phi, theta), the indices of its points of positive weight (int arrays), positions in order of first appearance. optimize_points forms one residual block per position in this order, the order of its position_covariances.
    """
def is_rigid(T: typing.Any, tolerance: typing.SupportsFloat | typing.SupportsIndex = 1e-09) -> bool:
    """
    True if T is a homogeneous rigid transform [R t; 0 1] with R a proper rotation.
    """
def kabsch(a: typing.Any, b: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rigid 4x4 transform [R t; 0 1] minimising sum |R a_i + t - b_i|^2 for corresponding rows of a and b, shape (N, 3), N >= 3 (eq. 51-60): H = sum (a_i - ā)(b_i - b̄)^T = U S V^T, R = V diag(1, 1, det(V U^T)) U^T (always det R = +1), t = b̄ - R ā.
    """
def line_constellation(q0: typing.Any, d0: typing.Any, q1: typing.Any, d1: typing.Any, angle_tolerance: typing.SupportsFloat | typing.SupportsIndex = 1e-09, distance_tolerance: typing.SupportsFloat | typing.SupportsIndex = 1e-09) -> LineConstellation:
    """
    Closest points and relation of L0(s) = q0 + s d0 and L1(t) = q1 + t d1 (eq. 33-42); directions need not be unit. Parallel if the sine of the angle <= angle_tolerance (then s = 0 and t = d1.(q0 - q1) / |d1|^2, eq. 41); intersecting / identical if the distance <= distance_tolerance (metres).
    """
def matrix_to_euler_pose(T: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    (alpha, beta, gamma, tx, ty, tz) of a rigid 4x4 transform, as in Tables 2 and 7.
    """
def optimize_points(model: KinematicModel, phi: typing.Any, theta: typing.Any, tool: typing.Any, local: typing.Any, measured: typing.Any, weights: typing.Any = None, *, sources: typing.Any = None, distances: typing.Any = None, pixels: typing.Any = None, options: OptimizeOptions | None = None, **kwargs) -> OptimizeResult:
    """
    Refine `model` against measured points (paper Sec. 4.3, eq. 98-99): bounded Levenberg-Marquardt
    (Ceres) over the base, DH and tool parameters, residual = model point - measured point.
    
    Point i was measured at control readings (phi[i], theta[i]) as `measured[i]` (reference frame,
    m); it is the point `local[i]` (m) of tool `tool[i]`, or, by `sources[i]`: "point" (that local
    point), "edm" (the EDM point of the distance reading `distances[i]`, through the model's EDM
    error), "pixel" (the point at ray length `distances[i]` on the view ray of pixel `pixels[i]` of
    the tool's camera, through its K and lens distortion). The model's encoder errors turn the
    readings into angles. With sensors='identified' (default) the lens distortion, encoder harmonics
    and EDM scale / cyclic error that the points identify are estimated too (result.identification).
    Points with equal controls form one residual block.
    
    options: an OptimizeOptions (default: its defaults); further keyword arguments set its fields
        for this call, e.g. gauge="free", loss="huber", constant=["joint1"], callback=f (see
        OptimizeOptions for every field, its meaning and its default).
    
    The GIL is released while Ceres runs (except inside the callback).
    """
def oriented_circle_3d(points: typing.Any) -> Circle3D:
    """
    fit_circle_3d with the normal sign-corrected by eq. 31-32 using the first two points, which must be recorded at increasing control values less than pi apart (footnote 6): the rotation from point 0 to point 1 is then positive about the normal.
    """
def pose_kernel() -> str:
    """
    The variant tool_pose uses now (the best available by default).
    """
def refinement_residuals(model: KinematicModel, phi: typing.Any, theta: typing.Any, tool: typing.Any, local: typing.Any, measured: typing.Any, weights: typing.Any = None, *, sources: typing.Any = None, distances: typing.Any = None, pixels: typing.Any = None, parameters: typing.Any = None, options: OptimizeOptions | None = None, **kwargs) -> dict:
    """
    The refinement's residuals and their Jacobian by its free parameters: the problem
    optimize_points would solve for the same arguments (same weighting, gauge, `constant`, sensor
    terms identified at the start, position_covariances whitening), each control position's cost
    function of the Ceres refinement (rtsceres' PositionCost, paper Sec. 4.3 eq. 99 with eq. 10
    applied right to left) evaluated by ceres::CostFunction::Evaluate with Jacobians: analytic, or
    Ceres's automatic differentiation (Jets) with derivatives="automatic". Nothing is solved.
    
    Returns a dict:
      residuals        (3n,) rows 3i..3i+2 of point i: sqrt(w_i) (model point - measured point)
                       (whitened within its position with position_covariances; 0 for weight 0;
                       a robust loss is not applied)
      jacobian         (3n, k) d residuals / d parameters
      parameters       (k,) the free parameters where evaluated, solver coordinates in block order:
                       Euler angles (rotations="euler") or chart coordinates about the start's
                       rotations ("manifold": 0 at the start), m, rad, the sensor terms' units
      parameter_names  k names ("base.alpha" or "base.w1", "joint1.d", "tool.cam.tx", "camera.cam.k1")
      held             what the gauge, `constant` and the identification hold
    
    parameters: (k,) values to evaluate at instead of the start's (same order and coordinates), e.g.
        a least-squares solver's iterate; the start model still defines the problem (its charts,
        which sensor terms are free). With rotations="euler", gauge="free", sensors="none" the k = 26
        parameters are eq. 99's (base, joints, tools in name order; Euler angles ZYX).
    Other arguments as for optimize_points.
    """
def rigid_inverse(T: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Inverse [R^T, -R^T t; 0 1] of a rigid transform (exact to round-off).
    """
def rotation_to_euler_zyx(R: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    ZYX Euler angles (alpha, beta, gamma) of a rotation (eq. 83), beta in [-pi/2, pi/2]; at the gimbal lock beta = +-pi/2 gamma = 0 is chosen and the angles still reproduce R.
    """
def set_pose_kernel(name: str) -> None:
    """
    Selects the tool_pose kernel variant by name, or 'auto' for the best available; process-wide. For comparisons and benchmarks: every variant computes the same poses to round-off.
    """
def so3_exp(w: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotation matrices (..., 3, 3) of rotation vectors w (..., 3): the rotation by |w| rad about w / |w| (Exp of so(3), Rodrigues), exact to round-off also for tiny |w|.
    """
def so3_log(R: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotation vectors w (..., 3), |w| in [0, pi], of rotation matrices R (..., 3, 3) (Log of SO(3)): so3_exp(so3_log(R)) == R to round-off, exact near the identity and up to a half turn.
    """
AIM_MAX_HALVINGS: int = 30
AIM_MAX_ITERATIONS: int = 40
AIM_MAX_STEP: float = 0.5
AIM_MIN_RANGE: float = 1e-06
AIM_RESIDUAL_FLOOR_ULPS: float = 64.0
AIM_RESIDUAL_TOLERANCE: float = 1e-12
AIM_STEP_TOLERANCE: float = 1e-09
COLLINEAR_TOLERANCE: float = 1e-09
IDENTIFICATION_TOLERANCE: float = 1e-06
LINE_ANGLE_TOLERANCE: float = 1e-09
LINE_DISTANCE_TOLERANCE: float = 1e-09
MAX_CIRCLE_RESIDUAL_RATIO: float = 0.05
MAX_SENSOR_ERROR_SLOPE: float = 0.5
MIN_EDM_REFERENCE_SINE: float = 1e-06
RANK_TOLERANCE: float = 1e-10
RIGID_TOLERANCE: float = 1e-09
UNDISTORT_TOLERANCE: float = 1e-14
