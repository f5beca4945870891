//! NVRTC, CUDA's run-time compiler, loaded by hand: found where it is, checked before any call,
//! and a clear error when it is missing.
//!
//! cudarc's own NVRTC bindings search only the loader's path for names up to `libnvrtc.so.12` and
//! panic when none loads. A pip wheel (`nvidia-cuda-nvrtc-cu12`) puts the library in a Python
//! site-packages folder that no loader searches, and CUDA 13 names it `libnvrtc.so.13`; so this
//! module looks in order at [`NVRTC_PATH_ENV`] (the library itself, or a folder holding it), the
//! loader's search path (`LD_LIBRARY_PATH`, the ld cache) under every name CUDA 11 to 13 gives
//! it, the CUDA toolkit's folders (`/usr/local/cuda*/lib64`) and the wheels' folders
//! (`nvidia/cuda_nvrtc/lib`, `nvidia/cu13/lib`) of `VIRTUAL_ENV`, the user's and the system's
//! Python and `/opt/*/.venv`. NVRTC needs no GPU: it compiles on any machine.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::NVRTC_PATH_ENV;
use crate::{Error, Result};

type Program = *mut c_void;
type VersionFn = unsafe extern "C" fn(*mut c_int, *mut c_int) -> c_int;
type CreateFn = unsafe extern "C" fn(
    *mut Program,
    *const c_char,
    *const c_char,
    c_int,
    *const *const c_char,
    *const *const c_char,
) -> c_int;
type CompileFn = unsafe extern "C" fn(Program, c_int, *const *const c_char) -> c_int;
type SizeFn = unsafe extern "C" fn(Program, *mut usize) -> c_int;
type ReadFn = unsafe extern "C" fn(Program, *mut c_char) -> c_int;
type DestroyFn = unsafe extern "C" fn(*mut Program) -> c_int;
type NumArchsFn = unsafe extern "C" fn(*mut c_int) -> c_int;
type ArchsFn = unsafe extern "C" fn(*mut c_int) -> c_int;

/// How to get NVRTC, for every "not found" message.
const HOW_TO_GET: &str = "install the CUDA toolkit, or `pip install nvidia-cuda-nvrtc-cu12` and \
     set NIF_NVRTC_PATH to its `nvidia/cuda_nvrtc/lib` folder (or add that folder to \
     LD_LIBRARY_PATH); `--backend wgpu` or `--backend cpu` need none";

/// A loaded NVRTC library.
pub struct Nvrtc {
    /// Keeps the functions below valid; never unloaded.
    _lib: libloading::Library,
    path: String,
    version: (i32, i32),
    archs: Vec<i32>,
    create: CreateFn,
    compile: CompileFn,
    log_size: SizeFn,
    log: ReadFn,
    ptx_size: SizeFn,
    ptx: ReadFn,
    destroy: DestroyFn,
}

impl std::fmt::Debug for Nvrtc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Nvrtc")
            .field("path", &self.path)
            .field("version", &self.version)
            .finish_non_exhaustive()
    }
}

/// The file names NVRTC has had (CUDA 11 to 13), newest first, then the unversioned one.
const NAMES: [&str; 4] = [
    "libnvrtc.so.13",
    "libnvrtc.so.12",
    "libnvrtc.so.11.2",
    "libnvrtc.so",
];

/// Where a toolkit or a wheel keeps NVRTC: the folders to look in after the loader's path.
fn folders() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    // Toolkits, newest version first.
    let mut cuda: Vec<PathBuf> = read_dir_sorted(Path::new("/usr/local"))
        .into_iter()
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("cuda"))
        })
        .collect();
    cuda.reverse();
    for c in cuda {
        roots.push(c.join("lib64"));
        roots.push(c.join("targets/x86_64-linux/lib"));
    }
    // Python site-packages that may hold a wheel: a virtualenv, the user's, the system's, and
    // the virtualenvs under /opt (the device image's PyTorch lives there).
    let mut lib_dirs: Vec<PathBuf> = Vec::new();
    if let Some(v) = std::env::var_os("VIRTUAL_ENV") {
        lib_dirs.push(PathBuf::from(v).join("lib"));
    }
    if let Some(h) = std::env::var_os("HOME") {
        lib_dirs.push(PathBuf::from(&h).join(".local/lib"));
        lib_dirs.push(PathBuf::from(h).join(".cache/nif-nvrtc/lib"));
    }
    lib_dirs.push("/usr/local/lib".into());
    lib_dirs.push("/usr/lib".into());
    for opt in read_dir_sorted(Path::new("/opt")) {
        lib_dirs.push(opt.join(".venv/lib"));
        lib_dirs.push(opt.join("venv/lib"));
    }
    for lib in lib_dirs {
        for py in read_dir_sorted(&lib).into_iter().rev() {
            if !py
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("python3"))
            {
                continue;
            }
            for packages in ["site-packages", "dist-packages"] {
                let nvidia = py.join(packages).join("nvidia");
                roots.push(nvidia.join("cu13/lib"));
                roots.push(nvidia.join("cuda_nvrtc/lib"));
            }
        }
    }
    roots
}

/// The entries of `dir`, sorted by name (none if it cannot be read).
fn read_dir_sorted(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// The NVRTC libraries in folder `dir`, newest name first (`libnvrtc.so*`, not its builtins).
fn in_folder(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = read_dir_sorted(dir)
        .into_iter()
        .filter(|p| {
            p.file_name().is_some_and(|n| {
                let n = n.to_string_lossy();
                n.starts_with("libnvrtc.so") && !n.contains(".alt.")
            })
        })
        .collect();
    v.reverse();
    v
}

/// Every place to try, in order, as the loader should be given it.
fn candidates() -> Vec<PathBuf> {
    let mut c = Vec::new();
    if let Some(p) = std::env::var_os(NVRTC_PATH_ENV).map(PathBuf::from) {
        if p.is_dir() {
            c.extend(in_folder(&p));
        } else {
            c.push(p);
        }
    }
    c.extend(NAMES.iter().map(PathBuf::from));
    for dir in folders() {
        c.extend(in_folder(&dir));
    }
    c
}

impl Nvrtc {
    /// The NVRTC library, loaded once per process from the first place that has one; an error
    /// lists where it looked and how to get it.
    pub fn load() -> Result<&'static Self> {
        static NVRTC: OnceLock<std::result::Result<Nvrtc, String>> = OnceLock::new();
        NVRTC
            .get_or_init(Self::find)
            .as_ref()
            .map_err(|e| Error::Gpu(e.clone()))
    }

    fn find() -> std::result::Result<Self, String> {
        let mut tried = Vec::new();
        for path in candidates() {
            match Self::open(&path) {
                Ok(n) => return Ok(n),
                Err(e) => tried.push(e),
            }
        }
        let env = match std::env::var_os(NVRTC_PATH_ENV) {
            Some(v) => format!("{NVRTC_PATH_ENV}={}", v.to_string_lossy()),
            None => format!("{NVRTC_PATH_ENV} unset"),
        };
        Err(format!(
            "CUDA: NVRTC (libnvrtc), the run-time compiler the cuda backend builds its kernels \
             with, was not found ({env}; tried {} places, first: {}); {HOW_TO_GET}",
            tried.len(),
            tried.first().map_or("none", String::as_str)
        ))
    }

    /// Loads `path` (a file, or a bare name for the loader's search) and its functions.
    #[expect(
        unsafe_code,
        reason = "loading a C library and reading its functions' addresses is FFI"
    )]
    fn open(path: &Path) -> std::result::Result<Self, String> {
        let shown = path.display().to_string();
        // SAFETY: NVRTC's initialisers only set up the library itself.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| format!("{shown}: {e}"))?;
        macro_rules! sym {
            ($t:ty, $name:literal) => {
                // SAFETY: the type is NVRTC's C signature of that function (`nvrtc.h`).
                *unsafe { lib.get::<$t>($name) }
                    .map_err(|e| format!("{shown} is not NVRTC: {e}"))?
            };
        }
        let version_fn = sym!(VersionFn, b"nvrtcVersion\0");
        let num_archs = sym!(NumArchsFn, b"nvrtcGetNumSupportedArchs\0");
        let archs_fn = sym!(ArchsFn, b"nvrtcGetSupportedArchs\0");
        let mut n = Self {
            create: sym!(CreateFn, b"nvrtcCreateProgram\0"),
            compile: sym!(CompileFn, b"nvrtcCompileProgram\0"),
            log_size: sym!(SizeFn, b"nvrtcGetProgramLogSize\0"),
            log: sym!(ReadFn, b"nvrtcGetProgramLog\0"),
            ptx_size: sym!(SizeFn, b"nvrtcGetPTXSize\0"),
            ptx: sym!(ReadFn, b"nvrtcGetPTX\0"),
            destroy: sym!(DestroyFn, b"nvrtcDestroyProgram\0"),
            _lib: lib,
            path: shown.clone(),
            version: (0, 0),
            archs: Vec::new(),
        };
        let (mut major, mut minor, mut count) = (0, 0, 0);
        // SAFETY: out-pointers to locals.
        if unsafe { version_fn(&mut major, &mut minor) } != 0
            || unsafe { num_archs(&mut count) } != 0
        {
            return Err(format!("{shown}: NVRTC does not answer"));
        }
        n.version = (major, minor);
        n.archs = vec![0; count.max(0) as usize];
        // SAFETY: the buffer holds the `count` architectures NVRTC just announced.
        if unsafe { archs_fn(n.archs.as_mut_ptr()) } != 0 {
            return Err(format!("{shown}: NVRTC lists no architectures"));
        }
        Ok(n)
    }

    /// Where the library was loaded from.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// NVRTC's version (major, minor).
    pub fn version(&self) -> (i32, i32) {
        self.version
    }

    /// The architectures it compiles for (`90` for `sm_90`), ascending.
    pub fn archs(&self) -> &[i32] {
        &self.archs
    }

    /// The architecture to compile for on a device of compute capability `cc`: the device's own,
    /// or the newest NVRTC knows below it (whose PTX the driver compiles for the device).
    pub fn arch_for(&self, cc: (i32, i32)) -> Result<String> {
        let want = cc.0 * 10 + cc.1;
        self.archs
            .iter()
            .copied()
            .filter(|&a| a <= want)
            .max()
            .map(|a| format!("compute_{a}"))
            .ok_or_else(|| {
                Error::Gpu(format!(
                    "CUDA: NVRTC {}.{} ({}) compiles for none of the architectures up to the \
                     device's sm_{want}",
                    self.version.0, self.version.1, self.path
                ))
            })
    }

    /// Compiles the CUDA C++ translation unit `source` to PTX for `arch` (`sm_90`,
    /// `compute_80`, …); `name` (the network shape) is in any error, with NVRTC's log.
    #[expect(unsafe_code, reason = "calling NVRTC's C API")]
    pub fn compile_ptx(&self, source: &str, arch: &str, name: &str) -> Result<String> {
        let err = |what: &str| Error::Gpu(format!("CUDA: the kernel for {name}: {what}"));
        let src = CString::new(source).map_err(|_| err("the source holds a NUL byte"))?;
        let options: Vec<CString> = [
            format!("--gpu-architecture={arch}"),
            "--std=c++17".into(),
            // Contracted multiply-adds, as any GPU compiler makes them (docs/DESIGN.md: where
            // the GPU differs from the CPU).
            "--fmad=true".into(),
        ]
        .into_iter()
        .map(|o| CString::new(o).map_err(|_| err("an option holds a NUL byte")))
        .collect::<Result<_>>()?;
        let option_ptrs: Vec<*const c_char> = options.iter().map(|o| o.as_ptr()).collect();
        let mut prog: Program = std::ptr::null_mut();
        // SAFETY: NUL-terminated strings that outlive the call; no headers.
        let rc = unsafe {
            (self.create)(
                &mut prog,
                src.as_ptr(),
                c"nif_march.cu".as_ptr(),
                0,
                std::ptr::null(),
                std::ptr::null(),
            )
        };
        if rc != 0 {
            return Err(err(&format!("nvrtcCreateProgram failed (error {rc})")));
        }
        // SAFETY: `prog` is a live program, the options are NUL-terminated strings.
        let rc = unsafe { (self.compile)(prog, option_ptrs.len() as c_int, option_ptrs.as_ptr()) };
        let log = self.read(prog, self.log_size, self.log);
        let out = if rc != 0 {
            Err(err(&format!(
                "NVRTC {}.{} failed to compile it for {arch} (error {rc}):\n{}",
                self.version.0,
                self.version.1,
                log.unwrap_or_default()
            )))
        } else {
            self.read(prog, self.ptx_size, self.ptx)
                .ok_or_else(|| err("NVRTC returned no PTX"))
        };
        // SAFETY: `prog` is live and destroyed once.
        unsafe { (self.destroy)(&mut prog) };
        out
    }

    /// A string NVRTC hands out by size, then contents (the log, the PTX).
    #[expect(unsafe_code, reason = "calling NVRTC's C API")]
    fn read(&self, prog: Program, size: SizeFn, read: ReadFn) -> Option<String> {
        let mut n = 0usize;
        // SAFETY: `prog` is live; `n` an out-pointer.
        if unsafe { size(prog, &mut n) } != 0 {
            return None;
        }
        let mut buf = vec![0u8; n.max(1)];
        // SAFETY: the buffer holds the `n` bytes NVRTC announced.
        if unsafe { read(prog, buf.as_mut_ptr().cast()) } != 0 {
            return None;
        }
        let s = CStr::from_bytes_until_nul(&buf).ok()?;
        Some(s.to_string_lossy().into_owned())
    }
}
