//! The render worker: the jobs the viewer asks for, the replies that come back, and the engine
//! that renders them, either on a thread of its own (the window: the UI thread never waits for a
//! render) or inline on the calling thread (the tests: deterministic).

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::time::Duration;

use eframe::wgpu;
use nif_core::{Camera, Scene};
use nif_render::gpu::{Picture, TextureFrame, WgpuRenderer, create_texture};
use nif_render::{Frame, RenderSettings, Renderer};

/// One render asked of the worker.
#[derive(Clone, Debug)]
pub(crate) struct Job {
    /// Generation of the request (bumped on every change).
    pub generation: u64,
    /// Progressive level: the image is `W/2^level × H/2^level`.
    pub level: u32,
    /// The scene, isovalue applied.
    pub scene: Arc<Scene>,
    /// The camera at the level's resolution.
    pub camera: Camera,
    /// Marching settings.
    pub settings: RenderSettings,
    /// What a texture render paints (a [`Frame`] holds both).
    pub picture: Picture,
}

/// What a render produced.
#[derive(Debug)]
pub(crate) enum Rendered {
    /// Pixels on the CPU, to upload.
    Pixels(Frame),
    /// A texture on eframe's device, drawn as it is.
    Texture {
        /// Size and totals.
        frame: TextureFrame,
        /// The picture.
        texture: wgpu::Texture,
    },
}

/// What renders: a renderer of [`Frame`]s, or the wgpu backend on eframe's device.
pub enum Engine {
    /// Any backend; frames come back as pixels.
    Frames(Box<dyn Renderer>),
    /// The wgpu backend on the window's device; frames stay there as textures.
    Shared(Box<WgpuRenderer>),
}

impl Engine {
    fn device(&self) -> String {
        match self {
            Self::Frames(r) => r.device().to_string(),
            Self::Shared(r) => r.device().to_string(),
        }
    }

    fn run(&mut self, job: &Job) -> Result<Rendered, String> {
        match self {
            Self::Frames(r) => r
                .render(&job.scene, &job.camera, &job.settings)
                .map(Rendered::Pixels)
                .map_err(|e| e.to_string()),
            Self::Shared(r) => {
                let texture = create_texture(r.wgpu_device(), job.camera.width, job.camera.height)
                    .map_err(|e| e.to_string())?;
                let frame = r
                    .render_to_texture(
                        &job.scene,
                        &job.camera,
                        &job.settings,
                        job.picture,
                        &texture,
                    )
                    .map_err(|e| e.to_string())?;
                Ok(Rendered::Texture { frame, texture })
            }
        }
    }
}

/// A finished render.
#[derive(Debug)]
pub(crate) struct Reply {
    /// The job's generation.
    pub generation: u64,
    /// The job's level.
    pub level: u32,
    /// The frame, or what went wrong.
    pub frame: Result<Rendered, String>,
}

/// Where renders happen: on the calling thread ([`Worker::inline`], for tests) or on a thread
/// of its own (`Worker::spawn`, for the window).
pub struct Worker(Mode);

/// The two kinds of [`Worker`], kept private so that its messages stay crate-internal.
enum Mode {
    /// On the calling thread, at once (tests: deterministic).
    Inline {
        /// The renderer.
        engine: Engine,
        /// The last reply, not yet collected.
        ready: Option<Box<Reply>>,
    },
    /// On a thread of its own: jobs in, replies out.
    Thread {
        /// Jobs go here.
        jobs: Sender<Job>,
        /// Replies come back here.
        replies: Receiver<Reply>,
        /// Hung up by the thread once it has dropped its engine.
        gone: Receiver<()>,
    },
}

/// How long dropping a threaded [`Worker`] waits for its thread to finish the job in hand and
/// drop its renderer.
const THREAD_EXIT_WAIT: Duration = Duration::from_secs(5);

impl Worker {
    /// A worker that renders on the calling thread.
    pub fn inline(renderer: Box<dyn Renderer>) -> Self {
        Self::inline_engine(Engine::Frames(renderer))
    }

    /// A worker that renders with `engine` on the calling thread.
    pub fn inline_engine(engine: Engine) -> Self {
        Self(Mode::Inline {
            engine,
            ready: None,
        })
    }

    /// A worker that renders on a thread of its own, with the renderer `make` creates there, as
    /// the window's does (the tests of a slow frame use it).
    pub fn threaded<F>(make: F) -> Result<Self, String>
    where
        F: FnOnce() -> Box<dyn Renderer> + Send + 'static,
    {
        Self::spawn(move || Ok((Engine::Frames(make()), String::new())), || {}).map(|(w, ..)| w)
    }

    /// A worker thread whose engine `make` creates there (renderers need not be `Send`). It
    /// returns the renderer's device description, or the error that stopped its creation.
    /// `wake` is called after each reply (e.g. to repaint the UI).
    pub(crate) fn spawn<F, W>(make: F, wake: W) -> Result<(Self, String, String), String>
    where
        F: FnOnce() -> Result<(Engine, String), String> + Send + 'static,
        W: Fn() + Send + 'static,
    {
        let (jobs, job_rx) = channel::<Job>();
        let (reply_tx, replies) = channel::<Reply>();
        let (hello_tx, hello_rx) = channel::<Result<(String, String), String>>();
        let (gone_tx, gone) = channel::<()>();
        std::thread::Builder::new()
            .name("nif-view-render".into())
            .spawn(move || {
                // Declared before the engine, so dropped after it: the hang-up says the
                // renderer is gone.
                let _gone = gone_tx;
                let mut engine = match make() {
                    Ok((r, note)) => {
                        let _ = hello_tx.send(Ok((r.device(), note)));
                        r
                    }
                    Err(e) => {
                        let _ = hello_tx.send(Err(e));
                        return;
                    }
                };
                while let Ok(job) = job_rx.recv() {
                    let frame = engine.run(&job);
                    if reply_tx
                        .send(Reply {
                            generation: job.generation,
                            level: job.level,
                            frame,
                        })
                        .is_err()
                    {
                        return;
                    }
                    wake();
                }
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        let (device, note) = hello_rx
            .recv()
            .map_err(|_| "the render thread stopped before it created a renderer".to_string())??;
        Ok((
            Self(Mode::Thread {
                jobs,
                replies,
                gone,
            }),
            device,
            note,
        ))
    }

    /// Hands `job` to the worker; an inline worker renders it now.
    pub(crate) fn submit(&mut self, job: Job) -> Result<(), String> {
        match &mut self.0 {
            Mode::Inline { engine, ready } => {
                let frame = engine.run(&job);
                *ready = Some(Box::new(Reply {
                    generation: job.generation,
                    level: job.level,
                    frame,
                }));
                Ok(())
            }
            Mode::Thread { jobs, .. } => jobs
                .send(job)
                .map_err(|_| "the render thread has stopped".to_string()),
        }
    }

    /// The next finished render, if one is ready; never waits.
    pub(crate) fn poll(&mut self) -> Result<Option<Reply>, String> {
        match &mut self.0 {
            Mode::Inline { ready, .. } => Ok(ready.take().map(|r| *r)),
            Mode::Thread { replies, .. } => match replies.try_recv() {
                Ok(r) => Ok(Some(r)),
                Err(TryRecvError::Empty) => Ok(None),
                Err(TryRecvError::Disconnected) => Err("the render thread has stopped".into()),
            },
        }
    }
}

impl Drop for Worker {
    /// Hangs up on the render thread and waits (at most [`THREAD_EXIT_WAIT`]) until it has
    /// dropped its renderer. Left to itself the thread could tear its renderer down while the
    /// process exits, and the driver's teardown then races the exit handlers (seen on lavapipe
    /// under Xvfb: EGL's `dlclose` on the render thread, a segfault in `exit` on the main one).
    fn drop(&mut self) {
        if let Mode::Thread { jobs, gone, .. } = &mut self.0 {
            // Dropping the only sender ends the thread's loop once the job in hand is done.
            drop(std::mem::replace(jobs, channel().0));
            let _ = gone.recv_timeout(THREAD_EXIT_WAIT);
        }
    }
}

/// Worst-case ray steps per submission on the shared queue (see
/// [`WgpuRenderer::set_submission_steps`]): on a hardware GPU the window's frames then wait for
/// at most one such submission, not a whole frame. On a software adapter (lavapipe) the "GPU"
/// is the CPU the UI also draws on, so interleaving gains nothing and each split costs a UI
/// frame: one submission (measured: splitting stretched a 1100×720 refinement from seconds to
/// ~30 s under Xvfb). `NIF_VIEW_SUBMISSION_STEPS` overrides it (0: one submission).
pub(crate) fn submission_steps(software: bool) -> Option<u64> {
    let asked = std::env::var("NIF_VIEW_SUBMISSION_STEPS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok());
    match asked {
        Some(0) => None,
        Some(n) => Some(n),
        None if software => None,
        None => Some(1 << 26),
    }
}
