//! A thin, safe wrapper around Intel Embree 3 (the Debian `libembree-dev` 3.13.x build).
//!
//! Embree is the reference for this project: its hits are what our own traversal must
//! agree with, and its speed is what our benchmark is measured against. This module
//! therefore exposes exactly what the comparison needs and nothing more:
//!
//! * a [`Device`] (one `RTCDevice`, configured by Embree's config string, e.g. `"threads=1"`),
//! * a static [`Scene`] made of one triangle mesh (geomID 0) and optionally one user
//!   geometry of spheres/ellipsoids (geomID 1) whose intersection is computed by a Rust
//!   closure ([`SphereFn`]),
//! * closest-hit and any-hit queries for single rays and for 8-wide SoA packets.
//!
//! The FFI (`ffi.rs`) is hand written (no bindgen, no `embree` crate): `extern "C"` declarations for
//! exactly the calls used, and `#[repr(C)]` structs whose sizes, alignments and field
//! offsets are checked at compile time against the values of `/usr/include/embree3`
//! (Embree 3.13.5, `RTC_MAX_INSTANCE_LEVEL_COUNT == 1`, `RTC_MIN_WIDTH == 0`).
//!
//! Rays that Embree does not define behaviour for (non-finite origin or direction,
//! `t_min` negative, NaN or infinite, `t_max` NaN or smaller than `t_min`) are answered
//! as misses here without calling Embree.
//!
//! Embree warns that flush-to-zero / denormals-are-zero should be enabled in MXCSR on
//! every tracing thread for best performance; this module does not change MXCSR.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::marker::PhantomData;
use std::ptr::NonNull;
use std::sync::{Arc, Mutex};

use glam::Vec3;

/// Width of the ray packets used by [`Scene::intersect8`] and [`Scene::occluded8`].
pub const LANES: usize = 8;

/// Geometry ID of the triangle mesh inside every [`Scene`].
const TRIANGLE_GEOM_ID: u32 = 0;
/// Geometry ID of the sphere user geometry inside a [`Scene`] (when it has spheres).
const SPHERE_GEOM_ID: u32 = 1;

mod ffi;

// ---------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------

/// An `RTCError` code reported by Embree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorCode {
    Unknown,
    InvalidArgument,
    InvalidOperation,
    OutOfMemory,
    UnsupportedCpu,
    Cancelled,
    /// A code this wrapper does not know.
    Other(i32),
}

impl ErrorCode {
    fn from_raw(code: c_int) -> ErrorCode {
        match code {
            ffi::RTC_ERROR_UNKNOWN => ErrorCode::Unknown,
            ffi::RTC_ERROR_INVALID_ARGUMENT => ErrorCode::InvalidArgument,
            ffi::RTC_ERROR_INVALID_OPERATION => ErrorCode::InvalidOperation,
            ffi::RTC_ERROR_OUT_OF_MEMORY => ErrorCode::OutOfMemory,
            ffi::RTC_ERROR_UNSUPPORTED_CPU => ErrorCode::UnsupportedCpu,
            ffi::RTC_ERROR_CANCELLED => ErrorCode::Cancelled,
            other => ErrorCode::Other(other),
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ErrorCode::Unknown => f.write_str("RTC_ERROR_UNKNOWN"),
            ErrorCode::InvalidArgument => f.write_str("RTC_ERROR_INVALID_ARGUMENT"),
            ErrorCode::InvalidOperation => f.write_str("RTC_ERROR_INVALID_OPERATION"),
            ErrorCode::OutOfMemory => f.write_str("RTC_ERROR_OUT_OF_MEMORY"),
            ErrorCode::UnsupportedCpu => f.write_str("RTC_ERROR_UNSUPPORTED_CPU"),
            ErrorCode::Cancelled => f.write_str("RTC_ERROR_CANCELLED"),
            ErrorCode::Other(c) => write!(f, "RTCError {c}"),
        }
    }
}

/// Errors from creating an Embree device or building a scene.
#[derive(Debug, thiserror::Error)]
pub enum EmbreeError {
    /// The device config string contains a NUL byte.
    #[error("Embree config string contains a NUL byte: {0:?}")]
    InvalidConfig(String),
    /// `rtcNewDevice` returned no device.
    #[error("rtcNewDevice({config:?}) failed: {code}")]
    DeviceCreation { config: String, code: ErrorCode },
    /// Embree reported an error (via `rtcGetDeviceError` and, when available, the message
    /// from the device's error callback).
    #[error("Embree error during {operation}: {code}{}", if message.is_empty() { String::new() } else { format!(": {message}") })]
    Embree { operation: &'static str, code: ErrorCode, message: String },
    /// The scene input is inconsistent (checked before handing it to Embree).
    #[error("invalid Embree scene input: {0}")]
    InvalidInput(String),
}

/// Receives messages from Embree's error callback. Shared (via `Arc`) by a [`Device`] and
/// all its [`Scene`]s, so that it outlives the `RTCDevice` that points at it.
#[derive(Default)]
struct ErrorState {
    last_message: Mutex<Option<String>>,
}

impl ErrorState {
    fn take(&self) -> Option<String> {
        self.last_message.lock().unwrap_or_else(|e| e.into_inner()).take()
    }
}

/// Embree's error callback: records the message for the next `check`.
unsafe extern "C" fn error_callback(user_ptr: *mut c_void, code: c_int, msg: *const c_char) {
    if user_ptr.is_null() {
        return;
    }
    // SAFETY: `user_ptr` is the `ErrorState` inside the `Arc` registered in `Device::new`;
    // every `Device` and `Scene` holding that `RTCDevice` alive also holds a clone of the
    // `Arc`, and releases its Embree handle before dropping the clone, so the state outlives
    // every call Embree can make to this callback. Only `&` access (behind a `Mutex`).
    let state = unsafe { &*(user_ptr as *const ErrorState) };
    let text = if msg.is_null() {
        String::new()
    } else {
        // SAFETY: Embree passes a NUL-terminated C string valid for the duration of the call.
        unsafe { CStr::from_ptr(msg) }.to_string_lossy().into_owned()
    };
    let text = format!("{}: {}", ErrorCode::from_raw(code), text);
    *state.last_message.lock().unwrap_or_else(|e| e.into_inner()) = Some(text);
}

/// Reads (and thereby clears) this thread's Embree error code for `device`.
fn check(device: ffi::RTCDevice, errors: &ErrorState, operation: &'static str) -> Result<(), EmbreeError> {
    // SAFETY: `device` is a live RTCDevice handle (owned by a `Device` or retained by a `Scene`).
    let code = unsafe { ffi::rtcGetDeviceError(device) };
    if code == ffi::RTC_ERROR_NONE {
        return Ok(());
    }
    Err(EmbreeError::Embree {
        operation,
        code: ErrorCode::from_raw(code),
        message: errors.take().unwrap_or_default(),
    })
}

// ---------------------------------------------------------------------------------------
// Device
// ---------------------------------------------------------------------------------------

/// Build quality of Embree's BVH.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quality {
    Low,
    Medium,
    High,
}

impl Quality {
    fn raw(self) -> c_int {
        match self {
            Quality::Low => ffi::RTC_BUILD_QUALITY_LOW,
            Quality::Medium => ffi::RTC_BUILD_QUALITY_MEDIUM,
            Quality::High => ffi::RTC_BUILD_QUALITY_HIGH,
        }
    }
}

/// An Embree device (`RTCDevice`). Released on drop; scenes created from it keep the
/// underlying Embree device alive on their own.
pub struct Device {
    raw: ffi::RTCDevice,
    errors: Arc<ErrorState>,
    config: String,
}

// SAFETY: Embree's device API is thread-safe (scenes may be created and queried from any
// thread, reference counts are atomic); `errors` is an `Arc<Mutex<..>>` and `config` is
// immutable. Nothing in `Device` is tied to the creating thread.
unsafe impl Send for Device {}
// SAFETY: see `Send`; `&Device` only allows property reads, error checks and scene creation,
// all of which Embree permits concurrently.
unsafe impl Sync for Device {}

impl std::fmt::Debug for Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Device").field("config", &self.config).finish_non_exhaustive()
    }
}

impl Device {
    /// Creates a device. `config` is passed to `rtcNewDevice`, e.g. `"threads=1"` or
    /// `"verbose=1"` (which makes Embree print its build, ISA and tasking details to stdout).
    /// Note that Embree 3 silently accepts unknown config keys.
    pub fn new(config: &str) -> Result<Device, EmbreeError> {
        let c_config = CString::new(config).map_err(|_| EmbreeError::InvalidConfig(config.to_owned()))?;
        // SAFETY: `c_config` is a valid NUL-terminated string that outlives the call.
        let raw = unsafe { ffi::rtcNewDevice(c_config.as_ptr()) };
        if raw.is_null() {
            // SAFETY: a null device asks for the thread-local error of failed device creation.
            let code = unsafe { ffi::rtcGetDeviceError(std::ptr::null_mut()) };
            return Err(EmbreeError::DeviceCreation {
                config: config.to_owned(),
                code: ErrorCode::from_raw(code),
            });
        }
        let errors = Arc::new(ErrorState::default());
        let device = Device { raw, errors, config: config.to_owned() };
        // SAFETY: `raw` is a live device; the user pointer is the `Arc`'s heap data, which stays
        // at a fixed address and outlives the device (see `error_callback`).
        unsafe {
            ffi::rtcSetDeviceErrorFunction(
                device.raw,
                Some(error_callback),
                Arc::as_ptr(&device.errors) as *mut c_void,
            )
        };
        check(device.raw, &device.errors, "rtcNewDevice")?;
        Ok(device)
    }

    fn property(&self, prop: c_int) -> isize {
        // SAFETY: `self.raw` is a live device; `prop` is one of the RTCDeviceProperty values
        // declared in rtcore_device.h.
        let value = unsafe { ffi::rtcGetDeviceProperty(self.raw, prop) };
        // A failed property read only sets the error code; clear it so it cannot be
        // mistaken for an error of a later operation.
        let _ = check(self.raw, &self.errors, "rtcGetDeviceProperty");
        value
    }

    /// The Embree library version as (major, minor, patch), e.g. (3, 13, 5).
    pub fn version(&self) -> (u32, u32, u32) {
        (
            self.property(ffi::RTC_DEVICE_PROPERTY_VERSION_MAJOR) as u32,
            self.property(ffi::RTC_DEVICE_PROPERTY_VERSION_MINOR) as u32,
            self.property(ffi::RTC_DEVICE_PROPERTY_VERSION_PATCH) as u32,
        )
    }

    /// `"Embree 3.13.5"`.
    pub fn version_string(&self) -> String {
        let (major, minor, patch) = self.version();
        format!("Embree {major}.{minor}.{patch}")
    }

    /// The ISA Embree dispatches to on this machine: the best of the targets compiled into
    /// Debian's libembree3 (SSE2, SSE4.2, AVX, AVX2, AVX512) that this CPU supports.
    /// Embree 3 has no API reporting its choice, so this mirrors its CPU-feature rules; an
    /// `isa=` / `max_isa=` key in the device config is reported alongside.
    /// Run with config `"verbose=1"` to have Embree print its own view.
    pub fn isa_name(&self) -> String {
        let detected = detect_isa();
        let forced: Vec<&str> = self
            .config
            .split(',')
            .map(str::trim)
            .filter(|kv| kv.starts_with("isa=") || kv.starts_with("max_isa="))
            .collect();
        if forced.is_empty() {
            detected.to_owned()
        } else {
            format!("{detected} (config {})", forced.join(","))
        }
    }

    /// One line for benchmark reports, e.g.
    /// `Embree 3.13.5, ISA AVX512, native packets 4/8/16: yes/yes/yes, tasking TBB, ray masks on, ...`.
    pub fn description(&self) -> String {
        let yn = |p| if self.property(p) != 0 { "yes" } else { "no" };
        let on = |p| if self.property(p) != 0 { "on" } else { "off" };
        let tasking = match self.property(ffi::RTC_DEVICE_PROPERTY_TASKING_SYSTEM) {
            0 => "internal".to_owned(),
            1 => "TBB".to_owned(),
            2 => "PPL".to_owned(),
            other => format!("#{other}"),
        };
        format!(
            "{}, ISA {}, native packets 4/8/16: {}/{}/{}, tasking {}, ray masks {}, filter functions {}, \
             backface culling {}, ignore invalid rays {}, config {:?}",
            self.version_string(),
            self.isa_name(),
            yn(ffi::RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED),
            yn(ffi::RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED),
            yn(ffi::RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED),
            tasking,
            on(ffi::RTC_DEVICE_PROPERTY_RAY_MASK_SUPPORTED),
            on(ffi::RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED),
            on(ffi::RTC_DEVICE_PROPERTY_BACKFACE_CULLING_ENABLED),
            on(ffi::RTC_DEVICE_PROPERTY_IGNORE_INVALID_RAYS_ENABLED),
            self.config,
        )
    }
}

/// Embree's ISA selection rules (common/sys/sysinfo.cpp) restricted to the targets of the
/// Debian build.
fn detect_isa() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        if has!("avx512f") && has!("avx512cd") && has!("avx512dq") && has!("avx512bw") && has!("avx512vl") {
            return "AVX512";
        }
        if has!("avx2") && has!("fma") && has!("bmi1") && has!("bmi2") && has!("lzcnt") {
            return "AVX2";
        }
        if has!("avx") {
            return "AVX";
        }
        if has!("sse4.2") && has!("popcnt") {
            return "SSE4.2";
        }
        "SSE2"
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        "unknown"
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: `self.raw` is the reference obtained from rtcNewDevice, released exactly once.
        // Scenes retain the device themselves, so this does not invalidate them.
        unsafe { ffi::rtcReleaseDevice(self.raw) };
    }
}

// ---------------------------------------------------------------------------------------
// Scene
// ---------------------------------------------------------------------------------------

/// Sphere (ellipsoid) intersection callback used for user geometry: given the sphere
/// index, ray origin, direction, t_min, t_max, returns Some(t) for the closest hit in
/// (t_min, t_max]. Results outside that interval are ignored.
///
/// It is called from Embree's traversal, possibly on several threads at once. A panic
/// inside it cannot unwind through Embree and aborts the process.
///
/// The lifetime lets the closure borrow the scene data it intersects (a plain
/// `dyn Fn + Sync` alias would default to `'static`); `&SphereFn` infers it.
pub type SphereFn<'a> = dyn Fn(u32, Vec3, Vec3, f32, f32) -> Option<f32> + Sync + 'a;

/// What the user-geometry callbacks receive as `geometryUserPtr`.
struct SphereUserData<'a> {
    sphere_fn: &'a SphereFn<'a>,
    bounds: Vec<ffi::RTCBounds>,
}

/// Releases an `RTCGeometry` reference on scope exit (after attaching, the scene holds its own).
struct GeometryGuard(ffi::RTCGeometry);

impl Drop for GeometryGuard {
    fn drop(&mut self) {
        // SAFETY: the handle came from rtcNewGeometry and this guard owns that one reference.
        unsafe { ffi::rtcReleaseGeometry(self.0) };
    }
}

/// A committed, static Embree scene (`RTCScene`). Released on drop.
pub struct Scene<'a> {
    raw: ffi::RTCScene,
    /// Retained (`rtcRetainDevice`) for the scene's lifetime; released in `Drop`.
    device: ffi::RTCDevice,
    errors: Arc<ErrorState>,
    triangle_count: u32,
    /// `Box::into_raw` of the user-geometry data; freed in `Drop` after the scene.
    user: Option<NonNull<SphereUserData<'a>>>,
    _sphere_fn: PhantomData<&'a SphereFn<'a>>,
}

// SAFETY: after `Scene::new` returns, the scene is committed and never modified again;
// Embree documents rtcIntersect*/rtcOccluded* on a committed scene as safe to call from
// any number of threads concurrently, and releasing it (Drop) from another thread is fine
// (atomic reference counts). The user-geometry data is immutable after commit and only read
// through `&`; the closure it points to is `Sync` (part of the `SphereFn` type), so calling
// it concurrently from Embree's callbacks on several threads is sound. `errors` is an
// `Arc<Mutex<..>>`.
unsafe impl Send for Scene<'_> {}
// SAFETY: see `Send`: every `&self` method only issues thread-safe Embree queries.
unsafe impl Sync for Scene<'_> {}

impl std::fmt::Debug for Scene<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("triangle_count", &self.triangle_count)
            .field("sphere_count", &self.sphere_count())
            .finish_non_exhaustive()
    }
}

/// True if Embree defines behaviour for this ray (segment within [0, inf], finite org/dir).
#[inline]
fn ray_is_valid(org: [f32; 3], dir: [f32; 3], t_min: f32, t_max: f32) -> bool {
    org.iter().all(|c| c.is_finite())
        && dir.iter().all(|c| c.is_finite())
        && t_min.is_finite()
        && t_min >= 0.0
        && t_max >= t_min // false for NaN
}

impl<'a> Scene<'a> {
    /// One triangle mesh geometry (geomID 0) holding `positions` (world space) and `indices`
    /// (3 per triangle), plus, if `sphere_count > 0` (`sphere_count = sphere_bounds.len()`),
    /// one user geometry (geomID 1) with `sphere_count` primitives whose bounds come from
    /// `sphere_bounds` (min, max per sphere) and whose intersect/occluded call `sphere_fn`.
    /// `quality` sets rtcSetSceneBuildQuality (and the geometry build quality), `robust` sets
    /// RTC_SCENE_FLAG_ROBUST.
    ///
    /// The mesh is copied into Embree-owned buffers, so `positions`/`indices` need not outlive
    /// the scene. An empty `indices` attaches no mesh (geomID 0 stays unused). Errors:
    /// an index out of range of `positions`, spheres without `sphere_fn`, non-finite or
    /// inverted sphere bounds, more than `u32::MAX` primitives, or any Embree error.
    pub fn new(
        device: &Device,
        positions: &[Vec3],
        indices: &[[u32; 3]],
        sphere_bounds: &[(Vec3, Vec3)],
        sphere_fn: Option<&'a SphereFn<'a>>,
        quality: Quality,
        robust: bool,
    ) -> Result<Scene<'a>, EmbreeError> {
        // --- Validate everything Embree would not check (out-of-range indices are UB there).
        let triangle_count = u32::try_from(indices.len())
            .map_err(|_| EmbreeError::InvalidInput(format!("{} triangles exceed u32", indices.len())))?;
        let sphere_count = u32::try_from(sphere_bounds.len())
            .map_err(|_| EmbreeError::InvalidInput(format!("{} spheres exceed u32", sphere_bounds.len())))?;
        if triangle_count.checked_add(sphere_count).is_none_or(|n| n == u32::MAX) {
            return Err(EmbreeError::InvalidInput(format!(
                "{triangle_count} triangles + {sphere_count} spheres do not fit the u32 primitive ids"
            )));
        }
        if let Some((t, tri)) =
            indices.iter().enumerate().find(|(_, tri)| tri.iter().any(|&i| i as usize >= positions.len()))
        {
            return Err(EmbreeError::InvalidInput(format!(
                "triangle {t} has index {tri:?} but there are only {} positions",
                positions.len()
            )));
        }
        let sphere_fn = match (sphere_count, sphere_fn) {
            (0, _) => None,
            (_, Some(f)) => Some(f),
            (_, None) => {
                return Err(EmbreeError::InvalidInput(format!(
                    "{sphere_count} sphere bounds given but no sphere_fn"
                )));
            }
        };
        let mut bounds = Vec::with_capacity(sphere_bounds.len());
        for (i, &(lo, hi)) in sphere_bounds.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo.cmple(hi).all()) {
                return Err(EmbreeError::InvalidInput(format!("sphere {i} has invalid bounds {lo} .. {hi}")));
            }
            bounds.push(ffi::RTCBounds {
                lower_x: lo.x,
                lower_y: lo.y,
                lower_z: lo.z,
                align0: 0.0,
                upper_x: hi.x,
                upper_y: hi.y,
                upper_z: hi.z,
                align1: 0.0,
            });
        }

        // --- Scene object first, so that `Drop` cleans up on every error path below.
        let errors = Arc::clone(&device.errors);
        // SAFETY: `device.raw` is a live device.
        let raw = unsafe { ffi::rtcNewScene(device.raw) };
        check(device.raw, &errors, "rtcNewScene")?;
        if raw.is_null() {
            return Err(EmbreeError::Embree {
                operation: "rtcNewScene",
                code: ErrorCode::Unknown,
                message: "returned null".into(),
            });
        }
        // SAFETY: `device.raw` is live; this reference is released in `Scene::drop`.
        unsafe { ffi::rtcRetainDevice(device.raw) };
        let mut scene =
            Scene { raw, device: device.raw, errors, triangle_count, user: None, _sphere_fn: PhantomData };

        if triangle_count > 0 {
            scene.attach_triangles(positions, indices, quality)?;
        }
        if let Some(sphere_fn) = sphere_fn {
            let data = Box::new(SphereUserData { sphere_fn, bounds });
            let data = NonNull::from(Box::leak(data));
            scene.user = Some(data);
            scene.attach_spheres(data, sphere_count, quality)?;
        }

        // SAFETY: `scene.raw` is a live, not yet committed scene; the values are valid
        // RTCBuildQuality / RTCSceneFlags values.
        unsafe {
            ffi::rtcSetSceneBuildQuality(scene.raw, quality.raw());
            ffi::rtcSetSceneFlags(
                scene.raw,
                if robust { ffi::RTC_SCENE_FLAG_ROBUST } else { ffi::RTC_SCENE_FLAG_NONE },
            );
        }
        scene.check("rtcSetSceneBuildQuality/rtcSetSceneFlags")?;
        // SAFETY: all attached geometries are committed and their buffers/user data are alive
        // (Embree-owned buffers; user data owned by `scene`). The bounds callback runs here.
        unsafe { ffi::rtcCommitScene(scene.raw) };
        scene.check("rtcCommitScene")?;
        Ok(scene)
    }

    fn check(&self, operation: &'static str) -> Result<(), EmbreeError> {
        check(self.device, &self.errors, operation)
    }

    fn new_geometry(&self, kind: c_int, quality: Quality) -> Result<GeometryGuard, EmbreeError> {
        // SAFETY: `self.device` is live (retained by this scene); `kind` is a valid RTCGeometryType.
        let geometry = unsafe { ffi::rtcNewGeometry(self.device, kind) };
        self.check("rtcNewGeometry")?;
        if geometry.is_null() {
            return Err(EmbreeError::Embree {
                operation: "rtcNewGeometry",
                code: ErrorCode::Unknown,
                message: "returned null".into(),
            });
        }
        let guard = GeometryGuard(geometry);
        // SAFETY: `geometry` is a live, uncommitted geometry.
        unsafe { ffi::rtcSetGeometryBuildQuality(geometry, quality.raw()) };
        self.check("rtcSetGeometryBuildQuality")?;
        Ok(guard)
    }

    /// A new Embree-owned buffer of `items` elements of three 4-byte `T`s (stride 12) in
    /// `geometry`, as a slice to fill before the geometry is committed (borrowed from the guard,
    /// which owns the geometry and so the buffer).
    fn new_buffer<'g, T>(
        &self,
        geometry: &'g mut GeometryGuard,
        kind: c_int,
        format: c_int,
        items: usize,
        operation: &'static str,
    ) -> Result<&'g mut [T], EmbreeError> {
        const { assert!(size_of::<T>() == 4) };
        // SAFETY: live, uncommitted geometry; `format` has three 4-byte components, so stride 12
        // and `items` items. Embree allocates (and pads for its 16-byte vector loads) a buffer it
        // owns until the geometry is released.
        let ptr = unsafe { ffi::rtcSetNewGeometryBuffer(geometry.0, kind, 0, format, 12, items) };
        self.check(operation)?;
        let ptr = ptr.cast::<T>();
        if ptr.is_null() || !ptr.is_aligned() {
            return Err(EmbreeError::Embree {
                operation,
                code: ErrorCode::Unknown,
                message: format!("unusable buffer pointer {ptr:p}"),
            });
        }
        // SAFETY: Embree returned a non-null, aligned buffer of at least 12 * items bytes that
        // nothing else accesses until commit.
        Ok(unsafe { std::slice::from_raw_parts_mut(ptr, items * 3) })
    }

    fn attach_triangles(
        &self,
        positions: &[Vec3],
        indices: &[[u32; 3]],
        quality: Quality,
    ) -> Result<(), EmbreeError> {
        let mut geometry = self.new_geometry(ffi::RTC_GEOMETRY_TYPE_TRIANGLE, quality)?;
        let vertices = self.new_buffer::<f32>(
            &mut geometry,
            ffi::RTC_BUFFER_TYPE_VERTEX,
            ffi::RTC_FORMAT_FLOAT3,
            positions.len(),
            "rtcSetNewGeometryBuffer(vertex)",
        )?;
        for (dst, p) in vertices.chunks_exact_mut(3).zip(positions) {
            dst.copy_from_slice(&p.to_array());
        }
        let index_slots = self.new_buffer::<u32>(
            &mut geometry,
            ffi::RTC_BUFFER_TYPE_INDEX,
            ffi::RTC_FORMAT_UINT3,
            indices.len(),
            "rtcSetNewGeometryBuffer(index)",
        )?;
        for (dst, tri) in index_slots.chunks_exact_mut(3).zip(indices) {
            dst.copy_from_slice(tri);
        }

        // SAFETY: fully initialised buffers (indices validated against `positions.len()`);
        // the scene takes its own reference on attach, the guard drops ours.
        unsafe {
            ffi::rtcCommitGeometry(geometry.0);
            ffi::rtcAttachGeometryByID(self.raw, geometry.0, TRIANGLE_GEOM_ID);
        }
        self.check("attach triangle mesh")
    }

    fn attach_spheres(
        &self,
        data: NonNull<SphereUserData<'a>>,
        sphere_count: u32,
        quality: Quality,
    ) -> Result<(), EmbreeError> {
        let geometry = self.new_geometry(ffi::RTC_GEOMETRY_TYPE_USER, quality)?;
        let user_ptr = data.as_ptr().cast::<c_void>();
        // SAFETY: live user geometry. `user_ptr` points to a `SphereUserData` that lives until
        // `Scene::drop` frees it after releasing the scene (and with it the geometry), and
        // holds `sphere_count` bounds. The same pointer is given as geometry user data and as
        // bounds user pointer, so the callbacks see it whichever Embree passes.
        unsafe {
            ffi::rtcSetGeometryUserPrimitiveCount(geometry.0, sphere_count);
            ffi::rtcSetGeometryUserData(geometry.0, user_ptr);
            ffi::rtcSetGeometryBoundsFunction(geometry.0, Some(sphere_bounds_callback), user_ptr);
            ffi::rtcSetGeometryIntersectFunction(geometry.0, Some(sphere_intersect_callback));
            ffi::rtcSetGeometryOccludedFunction(geometry.0, Some(sphere_occluded_callback));
            ffi::rtcCommitGeometry(geometry.0);
            ffi::rtcAttachGeometryByID(self.raw, geometry.0, SPHERE_GEOM_ID);
        }
        self.check("attach sphere user geometry")
    }

    /// Number of triangles (prim ids `0..triangle_count`).
    pub fn triangle_count(&self) -> u32 {
        self.triangle_count
    }

    /// Number of spheres (prim ids `triangle_count..triangle_count + sphere_count`).
    pub fn sphere_count(&self) -> u32 {
        // SAFETY: `user` points to live data owned by this scene (freed only in Drop).
        self.user.map_or(0, |d| unsafe { d.as_ref() }.bounds.len() as u32)
    }

    #[inline]
    fn prim_of(&self, geom_id: u32, prim_id: u32) -> Option<u32> {
        match geom_id {
            TRIANGLE_GEOM_ID => Some(prim_id),
            SPHERE_GEOM_ID => Some(self.triangle_count + prim_id),
            _ => None,
        }
    }

    /// Closest hit: returns (prim, t) where prim is the triangle index for triangles, and
    /// triangle_count + sphere index for spheres.
    pub fn intersect1(&self, org: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<(u32, f32)> {
        if !ray_is_valid(org.to_array(), dir.to_array(), t_min, t_max) {
            return None;
        }
        let mut rayhit = ffi::RTCRayHit { ray: make_ray(org, dir, t_min, t_max), hit: empty_hit() };
        let mut context = ffi::RTCIntersectContext::new(ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        // SAFETY: committed scene; `context` initialised like rtcInitIntersectContext; `rayhit`
        // is a 16-byte aligned, fully initialised RTCRayHit with a valid ray.
        unsafe { ffi::rtcIntersect1(self.raw, &mut context, &mut rayhit) };
        if rayhit.hit.geomID == ffi::RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        self.prim_of(rayhit.hit.geomID, rayhit.hit.primID).map(|prim| (prim, rayhit.ray.tfar))
    }

    /// Any hit in [t_min, t_max] (Embree's tolerance at the interval ends applies).
    pub fn occluded1(&self, org: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        if !ray_is_valid(org.to_array(), dir.to_array(), t_min, t_max) {
            return false;
        }
        let mut ray = make_ray(org, dir, t_min, t_max);
        let mut context = ffi::RTCIntersectContext::new(ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        // SAFETY: committed scene; initialised context; 16-byte aligned, valid RTCRay.
        unsafe { ffi::rtcOccluded1(self.raw, &mut context, &mut ray) };
        ray.tfar == f32::NEG_INFINITY
    }

    /// Builds the packet; returns the -1/0 mask and whether any lane is active.
    fn make_packet<const N: usize>(
        valid: &[bool; N],
        org: &[[f32; N]; 3],
        dir: &[[f32; N]; 3],
        t_min: &[f32; N],
        t_max: &[f32; N],
    ) -> (ffi::ValidN<N>, ffi::RayPacket<N>, bool) {
        let mut mask = ffi::ValidN([0; N]);
        let mut ray = ffi::RayPacket {
            org_x: org[0],
            org_y: org[1],
            org_z: org[2],
            tnear: [0.0; N],
            dir_x: dir[0],
            dir_y: dir[1],
            dir_z: dir[2],
            time: [0.0; N],
            tfar: [0.0; N],
            mask: [u32::MAX; N],
            id: [0; N],
            flags: [0; N],
        };
        let mut any = false;
        for lane in 0..N {
            let o = [org[0][lane], org[1][lane], org[2][lane]];
            let d = [dir[0][lane], dir[1][lane], dir[2][lane]];
            if valid[lane] && ray_is_valid(o, d, t_min[lane], t_max[lane]) {
                mask.0[lane] = -1;
                ray.tnear[lane] = t_min[lane];
                ray.tfar[lane] = t_max[lane];
                any = true;
            } else {
                // Keep inactive lanes harmless: finite, empty segment.
                ray.org_x[lane] = 0.0;
                ray.org_y[lane] = 0.0;
                ray.org_z[lane] = 0.0;
                ray.dir_x[lane] = 0.0;
                ray.dir_y[lane] = 0.0;
                ray.dir_z[lane] = 1.0;
            }
        }
        (mask, ray, any)
    }

    fn context8(coherent: bool) -> ffi::RTCIntersectContext {
        ffi::RTCIntersectContext::new(if coherent {
            ffi::RTC_INTERSECT_CONTEXT_FLAG_COHERENT
        } else {
            ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT
        })
    }

    /// The empty hit record of an N-wide call.
    fn rayhit<const N: usize>(ray: ffi::RayPacket<N>) -> ffi::RayHitPacket<N> {
        ffi::RayHitPacket {
            ray,
            hit: ffi::HitPacket {
                Ng_x: [0.0; N],
                Ng_y: [0.0; N],
                Ng_z: [0.0; N],
                u: [0.0; N],
                v: [0.0; N],
                primID: [ffi::RTC_INVALID_GEOMETRY_ID; N],
                geomID: [ffi::RTC_INVALID_GEOMETRY_ID; N],
                instID: [[ffi::RTC_INVALID_GEOMETRY_ID; N]],
            },
        }
    }

    /// The closest hits of an N-wide call, lane by lane.
    fn hits_of<const N: usize>(
        &self,
        mask: &ffi::ValidN<N>,
        rayhit: &ffi::RayHitPacket<N>,
    ) -> [Option<(u32, f32)>; N] {
        std::array::from_fn(|lane| {
            let geom_id = rayhit.hit.geomID[lane];
            if mask.0[lane] == 0 || geom_id == ffi::RTC_INVALID_GEOMETRY_ID {
                return None;
            }
            self.prim_of(geom_id, rayhit.hit.primID[lane]).map(|prim| (prim, rayhit.ray.tfar[lane]))
        })
    }

    /// 8-wide packet, SoA: `org[axis][lane]`, `dir[axis][lane]`. Inactive lanes
    /// (`valid[lane] == false`) get None. `coherent` selects
    /// RTC_INTERSECT_CONTEXT_FLAG_COHERENT instead of the default incoherent flag.
    pub fn intersect8(
        &self,
        valid: &[bool; LANES],
        org: &[[f32; LANES]; 3],
        dir: &[[f32; LANES]; 3],
        t_min: &[f32; LANES],
        t_max: &[f32; LANES],
        coherent: bool,
    ) -> [Option<(u32, f32)>; LANES] {
        self.intersect_n(ffi::rtcIntersect8, (valid, org, dir, t_min, t_max), coherent)
    }

    /// 8-wide any-hit query, same layout and flags as [`Scene::intersect8`]. Inactive lanes
    /// get false.
    pub fn occluded8(
        &self,
        valid: &[bool; LANES],
        org: &[[f32; LANES]; 3],
        dir: &[[f32; LANES]; 3],
        t_min: &[f32; LANES],
        t_max: &[f32; LANES],
        coherent: bool,
    ) -> [bool; LANES] {
        self.occluded_n(ffi::rtcOccluded8, (valid, org, dir, t_min, t_max), coherent)
    }

    /// [`Scene::intersect8`] with 16-wide packets (`rtcIntersect16`; Embree runs it natively
    /// only on AVX-512, see [`Device::description`]).
    pub fn intersect16(
        &self,
        valid: &[bool; 16],
        org: &[[f32; 16]; 3],
        dir: &[[f32; 16]; 3],
        t_min: &[f32; 16],
        t_max: &[f32; 16],
        coherent: bool,
    ) -> [Option<(u32, f32)>; 16] {
        self.intersect_n(ffi::rtcIntersect16, (valid, org, dir, t_min, t_max), coherent)
    }

    /// [`Scene::occluded8`] with 16-wide packets (`rtcOccluded16`).
    pub fn occluded16(
        &self,
        valid: &[bool; 16],
        org: &[[f32; 16]; 3],
        dir: &[[f32; 16]; 3],
        t_min: &[f32; 16],
        t_max: &[f32; 16],
        coherent: bool,
    ) -> [bool; 16] {
        self.occluded_n(ffi::rtcOccluded16, (valid, org, dir, t_min, t_max), coherent)
    }

    /// An N-wide closest-hit call through `call` (`rtcIntersect8` or `rtcIntersect16`, whose
    /// packet is `N` wide).
    fn intersect_n<const N: usize>(
        &self,
        call: unsafe extern "C" fn(
            *const c_int,
            ffi::RTCScene,
            *mut ffi::RTCIntersectContext,
            *mut ffi::RayHitPacket<N>,
        ),
        (valid, org, dir, t_min, t_max): Packet<'_, N>,
        coherent: bool,
    ) -> [Option<(u32, f32)>; N] {
        let (mask, ray, any) = Self::make_packet(valid, org, dir, t_min, t_max);
        if !any {
            return [None; N];
        }
        let mut rayhit = Self::rayhit(ray);
        let mut context = Self::context8(coherent);
        // SAFETY: committed scene; `call` takes packets of `N` lanes; `mask` is a 64-byte aligned
        // int[N] of -1/0; `rayhit` is a 64-byte aligned, fully initialised RTCRayHitN whose
        // active lanes hold valid rays.
        unsafe { call(mask.0.as_ptr(), self.raw, &mut context, &mut rayhit) };
        self.hits_of(&mask, &rayhit)
    }

    /// An N-wide any-hit call through `call` (`rtcOccluded8` or `rtcOccluded16`).
    fn occluded_n<const N: usize>(
        &self,
        call: unsafe extern "C" fn(
            *const c_int,
            ffi::RTCScene,
            *mut ffi::RTCIntersectContext,
            *mut ffi::RayPacket<N>,
        ),
        (valid, org, dir, t_min, t_max): Packet<'_, N>,
        coherent: bool,
    ) -> [bool; N] {
        let (mask, mut ray, any) = Self::make_packet(valid, org, dir, t_min, t_max);
        if !any {
            return [false; N];
        }
        let mut context = Self::context8(coherent);
        // SAFETY: committed scene; `call` takes packets of `N` lanes; 64-byte aligned -1/0 mask;
        // 64-byte aligned, fully initialised RTCRayN whose active lanes hold valid rays.
        unsafe { call(mask.0.as_ptr(), self.raw, &mut context, &mut ray) };
        std::array::from_fn(|lane| mask.0[lane] != 0 && ray.tfar[lane] == f32::NEG_INFINITY)
    }
}

/// The SoA arrays of an N-wide call: `valid`, `org[axis]`, `dir[axis]`, `t_min`, `t_max`.
type Packet<'a, const N: usize> =
    (&'a [bool; N], &'a [[f32; N]; 3], &'a [[f32; N]; 3], &'a [f32; N], &'a [f32; N]);

impl Drop for Scene<'_> {
    fn drop(&mut self) {
        // SAFETY: `self.raw` is the scene reference from rtcNewScene and `self.device` the
        // reference taken by rtcRetainDevice; each is released exactly once. Releasing the
        // scene releases its geometries, after which no callback can reach the user data, so
        // it is freed last (it came from `Box::leak` in `Scene::new`).
        unsafe {
            ffi::rtcReleaseScene(self.raw);
            ffi::rtcReleaseDevice(self.device);
            if let Some(data) = self.user.take() {
                drop(Box::from_raw(data.as_ptr()));
            }
        }
    }
}

#[inline]
fn make_ray(org: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> ffi::RTCRay {
    ffi::RTCRay {
        org_x: org.x,
        org_y: org.y,
        org_z: org.z,
        tnear: t_min,
        dir_x: dir.x,
        dir_y: dir.y,
        dir_z: dir.z,
        time: 0.0,
        tfar: t_max,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

#[inline]
fn empty_hit() -> ffi::RTCHit {
    ffi::RTCHit {
        Ng_x: 0.0,
        Ng_y: 0.0,
        Ng_z: 0.0,
        u: 0.0,
        v: 0.0,
        primID: ffi::RTC_INVALID_GEOMETRY_ID,
        geomID: ffi::RTC_INVALID_GEOMETRY_ID,
        instID: [ffi::RTC_INVALID_GEOMETRY_ID],
    }
}

// ---------------------------------------------------------------------------------------
// User-geometry callbacks
// ---------------------------------------------------------------------------------------
//
// RTCRayN / RTCRayHitN are SoA blocks of 4-byte words with stride N (rtcore_ray.h helpers):
// ray: org_x 0, org_y 1, org_z 2, tnear 3, dir_x 4, dir_y 5, dir_z 6, time 7, tfar 8,
//      mask 9, id 10, flags 11; hit (starting at word 12*N of a RTCRayHitN): Ng_x 0, Ng_y 1,
//      Ng_z 2, u 3, v 4, primID 5, geomID 6, instID[0] 7.

const RAY_ORG_X: usize = 0;
const RAY_TNEAR: usize = 3;
const RAY_DIR_X: usize = 4;
const RAY_TFAR: usize = 8;
const RAY_WORDS: usize = 12;
const HIT_NG_X: usize = 0;
const HIT_U: usize = 3;
const HIT_V: usize = 4;
const HIT_PRIM_ID: usize = 5;
const HIT_GEOM_ID: usize = 6;
const HIT_INST_ID: usize = 7;

/// Reads lane `i` of an N-wide SoA ray: (org, dir, tnear, tfar).
///
/// # Safety
/// `ray` must point to at least `RAY_WORDS * n` readable 4-byte words and `i < n`.
#[inline]
unsafe fn read_ray_lane(ray: *const f32, n: usize, i: usize) -> (Vec3, Vec3, f32, f32) {
    // SAFETY: all indices are `< RAY_WORDS * n` by the caller's contract.
    unsafe {
        let at = |word: usize| *ray.add(word * n + i);
        (
            Vec3::new(at(RAY_ORG_X), at(RAY_ORG_X + 1), at(RAY_ORG_X + 2)),
            Vec3::new(at(RAY_DIR_X), at(RAY_DIR_X + 1), at(RAY_DIR_X + 2)),
            at(RAY_TNEAR),
            at(RAY_TFAR),
        )
    }
}

/// Calls the closure and keeps only results inside (t_min, t_max].
#[inline]
fn call_sphere(
    data: &SphereUserData<'_>,
    prim: u32,
    org: Vec3,
    dir: Vec3,
    t_min: f32,
    t_max: f32,
) -> Option<f32> {
    (data.sphere_fn)(prim, org, dir, t_min, t_max).filter(|&t| t > t_min && t <= t_max)
}

unsafe extern "C" fn sphere_bounds_callback(args: *const ffi::RTCBoundsFunctionArguments) {
    // SAFETY: Embree passes a valid argument struct for the duration of the call.
    let args = unsafe { &*args };
    // SAFETY: the user pointer is the live `SphereUserData` registered in `attach_spheres`
    // (only read through `&`).
    let data = unsafe { &*(args.geometryUserPtr as *const SphereUserData<'_>) };
    if let Some(b) = data.bounds.get(args.primID as usize) {
        // SAFETY: `bounds_o` points to a writable, aligned RTCBounds owned by Embree.
        unsafe { *args.bounds_o = *b };
    }
}

unsafe extern "C" fn sphere_intersect_callback(args: *const ffi::RTCIntersectFunctionNArguments) {
    // SAFETY: Embree passes a valid argument struct for the duration of the call.
    let args = unsafe { &*args };
    // SAFETY: geometry user data is the live `SphereUserData` set in `attach_spheres`.
    let data = unsafe { &*(args.geometryUserPtr as *const SphereUserData<'_>) };
    let n = args.N as usize;
    let words = args.rayhit.cast::<f32>();
    // SAFETY: the hit block of an RTCRayHitN starts after the 12*N ray words.
    let hit = unsafe { words.add(RAY_WORDS * n) };
    let hit_u32 = hit.cast::<u32>();
    // SAFETY: `context` is the caller's RTCIntersectContext (or null, then no instance).
    let inst_id = unsafe { args.context.as_ref() }.map_or(ffi::RTC_INVALID_GEOMETRY_ID, |c| c.instID[0]);
    for i in 0..n {
        // SAFETY: `valid` points to N ints.
        if unsafe { *args.valid.add(i) } == 0 {
            continue;
        }
        // SAFETY: `rayhit` holds (12 + 8) * N words (RTCRayHitN with one instance level), i < N.
        let (org, dir, t_min, t_max) = unsafe { read_ray_lane(words, n, i) };
        let Some(t) = call_sphere(data, args.primID, org, dir, t_min, t_max) else {
            continue;
        };
        // SAFETY: in-bounds writes to this lane's tfar and hit words (see layout above); Embree
        // owns the packet and expects the callback to update exactly these fields on a hit.
        unsafe {
            *words.add(RAY_TFAR * n + i) = t;
            *hit.add(HIT_NG_X * n + i) = 0.0;
            *hit.add((HIT_NG_X + 1) * n + i) = 0.0;
            *hit.add((HIT_NG_X + 2) * n + i) = 0.0;
            *hit.add(HIT_U * n + i) = 0.0;
            *hit.add(HIT_V * n + i) = 0.0;
            *hit_u32.add(HIT_PRIM_ID * n + i) = args.primID;
            *hit_u32.add(HIT_GEOM_ID * n + i) = args.geomID;
            *hit_u32.add(HIT_INST_ID * n + i) = inst_id;
        }
    }
}

unsafe extern "C" fn sphere_occluded_callback(args: *const ffi::RTCOccludedFunctionNArguments) {
    // SAFETY: Embree passes a valid argument struct for the duration of the call.
    let args = unsafe { &*args };
    // SAFETY: geometry user data is the live `SphereUserData` set in `attach_spheres`.
    let data = unsafe { &*(args.geometryUserPtr as *const SphereUserData<'_>) };
    let n = args.N as usize;
    let words = args.ray.cast::<f32>();
    for i in 0..n {
        // SAFETY: `valid` points to N ints.
        if unsafe { *args.valid.add(i) } == 0 {
            continue;
        }
        // SAFETY: `ray` holds 12 * N words, i < N.
        let (org, dir, t_min, t_max) = unsafe { read_ray_lane(words, n, i) };
        if call_sphere(data, args.primID, org, dir, t_min, t_max).is_some() {
            // SAFETY: in-bounds write of this lane's tfar; -inf is Embree's "occluded" marker.
            unsafe { *words.add(RAY_TFAR * n + i) = f32::NEG_INFINITY };
        }
    }
}
