//! Raw declarations mirroring the Embree 3 C headers (`/usr/include/embree3`, Embree 3.13.5),
//! only what the safe wrapper in [`super`] uses: written by hand (no bindgen), with the struct
//! layouts checked at compile time.
#![allow(non_camel_case_types, non_snake_case, dead_code)]

use std::ffi::{c_char, c_int, c_uint, c_void};
use std::mem::{align_of, offset_of, size_of};

pub type RTCDevice = *mut c_void;
pub type RTCScene = *mut c_void;
pub type RTCGeometry = *mut c_void;

pub const RTC_INVALID_GEOMETRY_ID: c_uint = u32::MAX;

// enum RTCError
pub const RTC_ERROR_NONE: c_int = 0;
pub const RTC_ERROR_UNKNOWN: c_int = 1;
pub const RTC_ERROR_INVALID_ARGUMENT: c_int = 2;
pub const RTC_ERROR_INVALID_OPERATION: c_int = 3;
pub const RTC_ERROR_OUT_OF_MEMORY: c_int = 4;
pub const RTC_ERROR_UNSUPPORTED_CPU: c_int = 5;
pub const RTC_ERROR_CANCELLED: c_int = 6;

// enum RTCDeviceProperty (subset)
pub const RTC_DEVICE_PROPERTY_VERSION: c_int = 0;
pub const RTC_DEVICE_PROPERTY_VERSION_MAJOR: c_int = 1;
pub const RTC_DEVICE_PROPERTY_VERSION_MINOR: c_int = 2;
pub const RTC_DEVICE_PROPERTY_VERSION_PATCH: c_int = 3;
pub const RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED: c_int = 32;
pub const RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED: c_int = 33;
pub const RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED: c_int = 34;
pub const RTC_DEVICE_PROPERTY_RAY_MASK_SUPPORTED: c_int = 64;
pub const RTC_DEVICE_PROPERTY_BACKFACE_CULLING_ENABLED: c_int = 65;
pub const RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED: c_int = 66;
pub const RTC_DEVICE_PROPERTY_IGNORE_INVALID_RAYS_ENABLED: c_int = 67;
pub const RTC_DEVICE_PROPERTY_TASKING_SYSTEM: c_int = 128;

// enum RTCGeometryType (subset)
pub const RTC_GEOMETRY_TYPE_TRIANGLE: c_int = 0;
pub const RTC_GEOMETRY_TYPE_USER: c_int = 120;

// enum RTCBufferType (subset)
pub const RTC_BUFFER_TYPE_INDEX: c_int = 0;
pub const RTC_BUFFER_TYPE_VERTEX: c_int = 1;

// enum RTCFormat (subset)
pub const RTC_FORMAT_UINT3: c_int = 0x5003;
pub const RTC_FORMAT_FLOAT3: c_int = 0x9003;

// enum RTCBuildQuality
pub const RTC_BUILD_QUALITY_LOW: c_int = 0;
pub const RTC_BUILD_QUALITY_MEDIUM: c_int = 1;
pub const RTC_BUILD_QUALITY_HIGH: c_int = 2;

// enum RTCSceneFlags (subset)
pub const RTC_SCENE_FLAG_NONE: c_int = 0;
pub const RTC_SCENE_FLAG_ROBUST: c_int = 1 << 2;

// enum RTCIntersectContextFlags
pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: c_int = 0;
pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: c_int = 1;

/// `struct RTCRay` (rtcore_ray.h), 16-byte aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug)]
pub struct RTCRay {
    pub org_x: f32,
    pub org_y: f32,
    pub org_z: f32,
    pub tnear: f32,
    pub dir_x: f32,
    pub dir_y: f32,
    pub dir_z: f32,
    pub time: f32,
    pub tfar: f32,
    pub mask: c_uint,
    pub id: c_uint,
    pub flags: c_uint,
}

/// `struct RTCHit` (rtcore_ray.h), 16-byte aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug)]
pub struct RTCHit {
    pub Ng_x: f32,
    pub Ng_y: f32,
    pub Ng_z: f32,
    pub u: f32,
    pub v: f32,
    pub primID: c_uint,
    pub geomID: c_uint,
    pub instID: [c_uint; 1],
}

/// `struct RTCRayHit` (rtcore_ray.h).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RTCRayHit {
    pub ray: RTCRay,
    pub hit: RTCHit,
}

/// `struct RTCRay8` / `RTCRay16` (rtcore_ray.h) for `N` = 8 / 16, SoA. Aligned to 64 bytes, which
/// meets both the 32 bytes of the 8-wide and the 64 of the 16-wide calls (every size is a multiple
/// of 64, so the layout is the C one).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub struct RayPacket<const N: usize> {
    pub org_x: [f32; N],
    pub org_y: [f32; N],
    pub org_z: [f32; N],
    pub tnear: [f32; N],
    pub dir_x: [f32; N],
    pub dir_y: [f32; N],
    pub dir_z: [f32; N],
    pub time: [f32; N],
    pub tfar: [f32; N],
    pub mask: [c_uint; N],
    pub id: [c_uint; N],
    pub flags: [c_uint; N],
}

/// `struct RTCHit8` / `RTCHit16` (rtcore_ray.h), SoA.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub struct HitPacket<const N: usize> {
    pub Ng_x: [f32; N],
    pub Ng_y: [f32; N],
    pub Ng_z: [f32; N],
    pub u: [f32; N],
    pub v: [f32; N],
    pub primID: [c_uint; N],
    pub geomID: [c_uint; N],
    pub instID: [[c_uint; N]; 1],
}

/// `struct RTCRayHit8` / `RTCRayHit16` (rtcore_ray.h).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RayHitPacket<const N: usize> {
    pub ray: RayPacket<N>,
    pub hit: HitPacket<N>,
}

pub type RTCRay8 = RayPacket<8>;
pub type RTCHit8 = HitPacket<8>;
pub type RTCRayHit8 = RayHitPacket<8>;
pub type RTCRay16 = RayPacket<16>;
pub type RTCRayHit16 = RayHitPacket<16>;

/// The `valid` argument of the N-wide calls: `int[N]` of -1 (active) / 0, which Embree requires
/// to be aligned like the packet.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub struct ValidN<const N: usize>(pub [c_int; N]);

/// `struct RTCBounds` (rtcore_common.h), 16-byte aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug)]
pub struct RTCBounds {
    pub lower_x: f32,
    pub lower_y: f32,
    pub lower_z: f32,
    pub align0: f32,
    pub upper_x: f32,
    pub upper_y: f32,
    pub upper_z: f32,
    pub align1: f32,
}

/// Opaque `struct RTCRayN` / `struct RTCRayHitN` (accessed as float/uint SoA of stride N).
#[repr(C)]
pub struct RTCRayN {
    _opaque: [u8; 0],
}
#[repr(C)]
pub struct RTCHitN {
    _opaque: [u8; 0],
}
#[repr(C)]
pub struct RTCRayHitN {
    _opaque: [u8; 0],
}

/// `RTCFilterFunctionN` (rtcore_common.h).
pub type RTCFilterFunctionN = Option<unsafe extern "C" fn(args: *const RTCFilterFunctionNArguments)>;

/// `struct RTCFilterFunctionNArguments` (rtcore_common.h); only referenced through
/// [`RTCIntersectContext::filter`], which this module always sets to null.
#[repr(C)]
pub struct RTCFilterFunctionNArguments {
    pub valid: *mut c_int,
    pub geometryUserPtr: *mut c_void,
    pub context: *mut RTCIntersectContext,
    pub ray: *mut RTCRayN,
    pub hit: *mut RTCHitN,
    pub N: c_uint,
}

/// `struct RTCIntersectContext` (rtcore_common.h) for `RTC_MAX_INSTANCE_LEVEL_COUNT == 1`
/// (no `instStackSize`) and `RTC_MIN_WIDTH == 0` (no `minWidthDistanceFactor`).
#[repr(C)]
pub struct RTCIntersectContext {
    pub flags: c_int,
    pub filter: RTCFilterFunctionN,
    pub instID: [c_uint; 1],
}

impl RTCIntersectContext {
    /// Equivalent of the inline `rtcInitIntersectContext`, with the given flags.
    pub fn new(flags: c_int) -> Self {
        RTCIntersectContext { flags, filter: None, instID: [RTC_INVALID_GEOMETRY_ID] }
    }
}

/// `struct RTCBoundsFunctionArguments` (rtcore_geometry.h).
#[repr(C)]
pub struct RTCBoundsFunctionArguments {
    pub geometryUserPtr: *mut c_void,
    pub primID: c_uint,
    pub timeStep: c_uint,
    pub bounds_o: *mut RTCBounds,
}

/// `struct RTCIntersectFunctionNArguments` (rtcore_geometry.h).
#[repr(C)]
pub struct RTCIntersectFunctionNArguments {
    pub valid: *mut c_int,
    pub geometryUserPtr: *mut c_void,
    pub primID: c_uint,
    pub context: *mut RTCIntersectContext,
    pub rayhit: *mut RTCRayHitN,
    pub N: c_uint,
    pub geomID: c_uint,
}

/// `struct RTCOccludedFunctionNArguments` (rtcore_geometry.h).
#[repr(C)]
pub struct RTCOccludedFunctionNArguments {
    pub valid: *mut c_int,
    pub geometryUserPtr: *mut c_void,
    pub primID: c_uint,
    pub context: *mut RTCIntersectContext,
    pub ray: *mut RTCRayN,
    pub N: c_uint,
    pub geomID: c_uint,
}

pub type RTCErrorFunction =
    Option<unsafe extern "C" fn(user_ptr: *mut c_void, code: c_int, msg: *const c_char)>;
pub type RTCBoundsFunction = Option<unsafe extern "C" fn(args: *const RTCBoundsFunctionArguments)>;
pub type RTCIntersectFunctionN = Option<unsafe extern "C" fn(args: *const RTCIntersectFunctionNArguments)>;
pub type RTCOccludedFunctionN = Option<unsafe extern "C" fn(args: *const RTCOccludedFunctionNArguments)>;

// Sizes, alignments and offsets as printed by a C program compiled against
// /usr/include/embree3 (Embree 3.13.5, x86_64).
const _: () = assert!(size_of::<RTCRay>() == 48 && align_of::<RTCRay>() == 16);
const _: () = assert!(size_of::<RTCHit>() == 32 && align_of::<RTCHit>() == 16);
const _: () = assert!(size_of::<RTCRayHit>() == 80 && align_of::<RTCRayHit>() == 16);
const _: () = assert!(offset_of!(RTCRay, tfar) == 32 && offset_of!(RTCRay, flags) == 44);
const _: () = assert!(offset_of!(RTCHit, primID) == 20 && offset_of!(RTCHit, instID) == 28);
const _: () = assert!(offset_of!(RTCRayHit, hit) == 48);
const _: () = assert!(size_of::<RTCRay8>() == 384 && align_of::<RTCRay8>() >= 32);
const _: () = assert!(size_of::<RTCHit8>() == 256 && align_of::<RTCHit8>() >= 32);
const _: () = assert!(size_of::<RTCRayHit8>() == 640 && align_of::<RTCRayHit8>() >= 32);
const _: () = assert!(offset_of!(RTCRay8, tfar) == 256 && offset_of!(RTCRay8, flags) == 352);
const _: () = assert!(offset_of!(RTCHit8, primID) == 160 && offset_of!(RTCHit8, instID) == 224);
const _: () = assert!(offset_of!(RTCRayHit8, hit) == 384);
const _: () = assert!(size_of::<ValidN<8>>() >= 32 && align_of::<ValidN<8>>() >= 32);
const _: () = assert!(size_of::<RTCRay16>() == 768 && align_of::<RTCRay16>() == 64);
const _: () = assert!(size_of::<RTCRayHit16>() == 1280 && align_of::<RTCRayHit16>() == 64);
const _: () = assert!(offset_of!(RTCRay16, tfar) == 512 && offset_of!(RTCRayHit16, hit) == 768);
const _: () = assert!(size_of::<ValidN<16>>() == 64 && align_of::<ValidN<16>>() == 64);
const _: () = assert!(size_of::<RTCBounds>() == 32 && align_of::<RTCBounds>() == 16);
const _: () = assert!(offset_of!(RTCBounds, upper_x) == 16);
const _: () = assert!(size_of::<RTCIntersectContext>() == 24 && align_of::<RTCIntersectContext>() == 8);
const _: () = assert!(offset_of!(RTCIntersectContext, filter) == 8);
const _: () = assert!(offset_of!(RTCIntersectContext, instID) == 16);
const _: () = assert!(size_of::<RTCFilterFunctionNArguments>() == 48);
const _: () = assert!(align_of::<RTCFilterFunctionNArguments>() == 8);
const _: () = assert!(offset_of!(RTCFilterFunctionNArguments, N) == 40);
const _: () = assert!(size_of::<RTCBoundsFunctionArguments>() == 24);
const _: () = assert!(align_of::<RTCBoundsFunctionArguments>() == 8);
const _: () = assert!(offset_of!(RTCBoundsFunctionArguments, primID) == 8);
const _: () = assert!(offset_of!(RTCBoundsFunctionArguments, timeStep) == 12);
const _: () = assert!(offset_of!(RTCBoundsFunctionArguments, bounds_o) == 16);
const _: () = assert!(size_of::<RTCIntersectFunctionNArguments>() == 48);
const _: () = assert!(align_of::<RTCIntersectFunctionNArguments>() == 8);
const _: () = assert!(offset_of!(RTCIntersectFunctionNArguments, primID) == 16);
const _: () = assert!(offset_of!(RTCIntersectFunctionNArguments, context) == 24);
const _: () = assert!(offset_of!(RTCIntersectFunctionNArguments, rayhit) == 32);
const _: () = assert!(offset_of!(RTCIntersectFunctionNArguments, N) == 40);
const _: () = assert!(offset_of!(RTCIntersectFunctionNArguments, geomID) == 44);
const _: () = assert!(size_of::<RTCOccludedFunctionNArguments>() == 48);
const _: () = assert!(align_of::<RTCOccludedFunctionNArguments>() == 8);
const _: () = assert!(offset_of!(RTCOccludedFunctionNArguments, ray) == 32);
const _: () = assert!(offset_of!(RTCOccludedFunctionNArguments, N) == 40);
const _: () = assert!(offset_of!(RTCOccludedFunctionNArguments, geomID) == 44);

// Linked by build.rs (`cargo:rustc-link-lib=embree3`) when the `embree` feature is on.
unsafe extern "C" {
    pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
    pub fn rtcRetainDevice(device: RTCDevice);
    pub fn rtcReleaseDevice(device: RTCDevice);
    pub fn rtcGetDeviceProperty(device: RTCDevice, prop: c_int) -> isize;
    pub fn rtcGetDeviceError(device: RTCDevice) -> c_int;
    pub fn rtcSetDeviceErrorFunction(device: RTCDevice, error: RTCErrorFunction, user_ptr: *mut c_void);

    pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
    pub fn rtcReleaseScene(scene: RTCScene);
    pub fn rtcAttachGeometryByID(scene: RTCScene, geometry: RTCGeometry, geom_id: c_uint);
    pub fn rtcCommitScene(scene: RTCScene);
    pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: c_int);
    pub fn rtcSetSceneFlags(scene: RTCScene, flags: c_int);

    pub fn rtcIntersect1(scene: RTCScene, context: *mut RTCIntersectContext, rayhit: *mut RTCRayHit);
    pub fn rtcIntersect8(
        valid: *const c_int,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit8,
    );
    pub fn rtcIntersect16(
        valid: *const c_int,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit16,
    );
    pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
    pub fn rtcOccluded16(
        valid: *const c_int,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        ray: *mut RTCRay16,
    );
    pub fn rtcOccluded8(
        valid: *const c_int,
        scene: RTCScene,
        context: *mut RTCIntersectContext,
        ray: *mut RTCRay8,
    );

    pub fn rtcNewGeometry(device: RTCDevice, kind: c_int) -> RTCGeometry;
    pub fn rtcReleaseGeometry(geometry: RTCGeometry);
    pub fn rtcCommitGeometry(geometry: RTCGeometry);
    pub fn rtcSetGeometryBuildQuality(geometry: RTCGeometry, quality: c_int);
    pub fn rtcSetNewGeometryBuffer(
        geometry: RTCGeometry,
        kind: c_int,
        slot: c_uint,
        format: c_int,
        byte_stride: usize,
        item_count: usize,
    ) -> *mut c_void;
    pub fn rtcSetGeometryUserData(geometry: RTCGeometry, ptr: *mut c_void);
    pub fn rtcSetGeometryUserPrimitiveCount(geometry: RTCGeometry, count: c_uint);
    pub fn rtcSetGeometryBoundsFunction(
        geometry: RTCGeometry,
        bounds: RTCBoundsFunction,
        user_ptr: *mut c_void,
    );
    pub fn rtcSetGeometryIntersectFunction(geometry: RTCGeometry, intersect: RTCIntersectFunctionN);
    pub fn rtcSetGeometryOccludedFunction(geometry: RTCGeometry, occluded: RTCOccludedFunctionN);
}
