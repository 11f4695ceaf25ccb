//! The wgpu backend of [`KernelBackend`]: WGSL compute shaders (`shaders/`)
//! build kernel bands, selected kernel rows and fused kernel products on any
//! Vulkan adapter, in f64 where the adapter has `SHADER_F64` and in f32
//! everywhere. A [`GpuContext`] finds the adapter once, compiles every
//! pipeline once and keeps a pool of buffers for reuse across calls
//! (Monte-Carlo studies call it thousands of times).
//!
//! Outputs larger than the adapter's storage-binding limit are computed in
//! bands and assembled, never truncated. Every device, validation or mapping
//! failure is an [`Error`], never a buffer of zeros.

/// The wgpu this backend is built on, for callers that open their own
/// device ([`GpuContext::from_device`]) with the matching version.
pub use wgpu;

use crate::error::{Error, Result};
use crate::kernel::{check_range, check_rows, primal_gram_cpu, FeedThrough, KernelBackend, KernelData, KernelSpec, PrimalLayout};
use faer::{Mat, MatRef};
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

const COMMON: &str = include_str!("../../../shaders/kernel_common.wgsl");
const GRAM: &str = include_str!("../../../shaders/gram.wgsl");
const GRAM_ROWS: &str = include_str!("../../../shaders/gram_rows.wgsl");
const APPLY: &str = include_str!("../../../shaders/apply.wgsl");
const THETA: &str = include_str!("../../../shaders/theta.wgsl");
const PRIMAL_GRAM: &str = include_str!("../../../shaders/primal_gram.wgsl");

/// Sample columns one primal-Gram dispatch sums over (the loop-length
/// caution of [`APPLY_MAX_ROWS`]); the dispatches of one Gram run back to
/// back in one compute pass, each adding to the same output.
const PRIMAL_CHUNK: usize = 1024;

/// Primal-Gram dispatches per queue submission.
const PRIMAL_DISPATCHES_PER_SUBMIT: usize = 256;

/// Kernel rows one product dispatch sums over; the host adds the partial
/// products. Measured on lavapipe (Mesa 22, LLVM 15): invocations whose loop
/// over a runs past ~1500 kernel rows returned wrong sums without any error,
/// while 1495 and every band of 1024 were exact. The test
/// `gpu_products_at_large_n` guards this.
const APPLY_MAX_ROWS: usize = 1024;

/// Floating-point precision of the GPU kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Precision {
    /// f32 (every adapter).
    F32,
    /// f64 (adapters with `SHADER_F64`).
    F64,
}

impl Precision {
    fn bytes(self) -> u64 {
        match self {
            Precision::F32 => 4,
            Precision::F64 => 8,
        }
    }
    fn alias(self) -> &'static str {
        match self {
            Precision::F32 => "alias real = f32;\n",
            Precision::F64 => "alias real = f64;\n",
        }
    }
    /// "f32" or "f64".
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Family {
    Gram,
    GramRows,
    Apply,
    Theta,
    PrimalGram,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    window: u32,
    col_shift: u32,
    const_u: u32,
    const_y: u32,
    c_factor: u32,
    feedthrough: u32,
    r: u32,
    l: u32,
    m: u32,
    row0: u32,
    col0: u32,
    nrows: u32,
    ncols: u32,
    size: u32,
    krows: u32,
    pad: u32,
}

/// The adapter, device, queue, compiled pipelines and a buffer pool.
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    has_f64: bool,
    binding_limit: AtomicU64,
    max_workgroups: u32,
    pipelines: Vec<((Family, Precision), wgpu::ComputePipeline)>,
    pool: Mutex<Vec<wgpu::Buffer>>,
    /// The first device error that no error scope caught (a lost or
    /// destroyed device, a failed buffer creation): wgpu's default handler
    /// would panic; the next kernel reports it as an error instead.
    uncaptured: Arc<Mutex<Option<String>>>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext").field("adapter", &self.info.name).field("f64", &self.has_f64).finish()
    }
}

fn shader_source(family: Family, precision: Precision) -> String {
    let body = match family {
        Family::Gram => GRAM,
        Family::GramRows => GRAM_ROWS,
        Family::Apply => APPLY,
        Family::Theta => THETA,
        Family::PrimalGram => PRIMAL_GRAM,
    };
    format!("{}{COMMON}\n{body}", precision.alias())
}

impl GpuContext {
    /// Finds a Vulkan adapter (a real GPU if there is one, else a software
    /// one such as Mesa's lavapipe), opens a device with f64 support where
    /// available, and compiles every kernel pipeline.
    pub fn new() -> Result<Self> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        }))
        .map_err(|e| {
            Error::GpuUnavailable(format!(
                "no Vulkan adapter found ({e}); install a driver, e.g. Mesa's lavapipe (apt-get install mesa-vulkan-drivers libvulkan1)"
            ))
        })?;
        let info = adapter.get_info();
        let has_f64 = adapter.features().contains(wgpu::Features::SHADER_F64);
        let limits = adapter.limits();
        let required_features = if has_f64 { wgpu::Features::SHADER_F64 } else { wgpu::Features::empty() };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lpvsid"),
            required_features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| Error::GpuUnavailable(format!("adapter '{}' refused a device: {e}", info.name)))?;
        GpuContext::from_device(device, queue, info)
    }

    /// A context on a device the caller opened (to share it with the
    /// caller's own work, or to choose the adapter): f64 kernels where the
    /// device was opened with `SHADER_F64`, buffer sizes within the
    /// device's limits. `info` is the adapter's, for the backend's name and
    /// the software-adapter check. Compiles every kernel pipeline.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Result<Self> {
        let uncaptured = Arc::new(Mutex::new(None::<String>));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut first) = sink.lock() {
                first.get_or_insert_with(|| e.to_string());
            }
        }));
        let has_f64 = device.features().contains(wgpu::Features::SHADER_F64);
        let limits = device.limits();
        let mut ctx = GpuContext {
            device,
            queue,
            info,
            has_f64,
            binding_limit: AtomicU64::new(limits.max_storage_buffer_binding_size.min(limits.max_buffer_size)),
            max_workgroups: limits.max_compute_workgroups_per_dimension,
            pipelines: Vec::new(),
            pool: Mutex::new(Vec::new()),
            uncaptured,
        };
        let precisions: &[Precision] = if has_f64 { &[Precision::F32, Precision::F64] } else { &[Precision::F32] };
        for &precision in precisions {
            for family in [Family::Gram, Family::GramRows, Family::Apply, Family::Theta, Family::PrimalGram] {
                let pipeline = ctx.compile(family, precision)?;
                ctx.pipelines.push(((family, precision), pipeline));
            }
        }
        Ok(ctx)
    }

    fn compile(&self, family: Family, precision: Precision) -> Result<wgpu::ComputePipeline> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("lpvsid kernel"),
            source: wgpu::ShaderSource::Wgsl(shader_source(family, precision).into()),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("lpvsid kernel"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("compiling the {family:?} {} shader: {e}", precision.name())));
        }
        Ok(pipeline)
    }

    /// The adapter's name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub fn adapter_name(&self) -> &str {
        &self.info.name
    }

    /// Whether the adapter is a software (CPU) implementation such as lavapipe.
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Whether f64 kernels are available (`SHADER_F64`).
    pub fn supports_f64(&self) -> bool {
        self.has_f64
    }

    /// The largest output one dispatch writes, in bytes (the adapter's
    /// storage-binding limit unless lowered).
    pub fn binding_limit(&self) -> u64 {
        self.binding_limit.load(Ordering::Relaxed)
    }

    /// Lowers the per-dispatch output size (testing the banding, or leaving
    /// memory to other work). Values above the adapter's limit are clamped.
    pub fn set_binding_limit(&self, bytes: u64) {
        let current = self.binding_limit();
        self.binding_limit.store(bytes.clamp(64, current.max(64)), Ordering::Relaxed);
    }

    /// A buffer holding `contents` (padded to 4 bytes), for `usage`. Not
    /// wgpu's `create_buffer_init`, which panics when the device is lost:
    /// here the failure is recorded and reported by the kernel that follows.
    fn upload(&self, label: &str, contents: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
        let size = (contents.len() as u64).max(4).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if contents.len() as u64 == size {
            self.queue.write_buffer(&buffer, 0, contents);
        } else {
            let mut padded = contents.to_vec();
            padded.resize(size as usize, 0);
            self.queue.write_buffer(&buffer, 0, &padded);
        }
        buffer
    }

    /// The device error no scope caught since the last call, if any.
    fn take_uncaptured(&self) -> Option<String> {
        self.uncaptured.lock().ok().and_then(|mut e| e.take())
    }

    fn pipeline(&self, family: Family, precision: Precision) -> &wgpu::ComputePipeline {
        &self.pipelines.iter().find(|(k, _)| *k == (family, precision)).expect("pipelines are compiled for every supported precision").1
    }

    /// A buffer of at least `size` bytes with exactly `usage`, from the pool if one fits.
    fn buffer(&self, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        let size = size.max(16).next_multiple_of(16);
        let mut pool = self.pool.lock().expect("buffer pool lock");
        if let Some(i) = pool.iter().position(|b| b.usage() == usage && b.size() >= size && b.size() <= 2 * size) {
            return pool.swap_remove(i);
        }
        drop(pool);
        self.device.create_buffer(&wgpu::BufferDescriptor { label: Some("lpvsid pool"), size, usage, mapped_at_creation: false })
    }

    fn give_back(&self, buffers: impl IntoIterator<Item = wgpu::Buffer>) {
        let mut pool = self.pool.lock().expect("buffer pool lock");
        pool.extend(buffers);
        // Keep the pool bounded: drop the oldest beyond 32 buffers.
        let excess = pool.len().saturating_sub(32);
        pool.drain(..excess);
    }
}

fn to_bytes(v: &[f64], precision: Precision) -> Vec<u8> {
    match precision {
        Precision::F64 => bytemuck::cast_slice(v).to_vec(),
        Precision::F32 => {
            let f: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            bytemuck::cast_slice(&f).to_vec()
        }
    }
}

fn from_bytes(b: &[u8], precision: Precision) -> Vec<f64> {
    match precision {
        Precision::F64 => bytemuck::pod_collect_to_vec::<u8, f64>(b),
        Precision::F32 => bytemuck::pod_collect_to_vec::<u8, f32>(b).into_iter().map(f64::from).collect(),
    }
}

/// The GPU implementation of [`KernelBackend`].
#[derive(Clone, Debug)]
pub struct GpuBackend {
    ctx: Arc<GpuContext>,
    precision: Precision,
}

impl GpuBackend {
    /// A backend on `ctx` in `precision` (`None`: f64 where the adapter has
    /// it, f32 otherwise). Asking for f64 on an adapter without it is an error.
    pub fn new(ctx: Arc<GpuContext>, precision: Option<Precision>) -> Result<Self> {
        let precision = precision.unwrap_or(if ctx.has_f64 { Precision::F64 } else { Precision::F32 });
        if precision == Precision::F64 && !ctx.has_f64 {
            return Err(Error::GpuUnavailable(format!("adapter '{}' has no SHADER_F64: use f32", ctx.info.name)));
        }
        Ok(GpuBackend { ctx, precision })
    }

    /// The precision the kernels run in.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The context (adapter, limits).
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    fn params(spec: &KernelSpec, data: &KernelData) -> Params {
        Params {
            window: spec.window as u32,
            col_shift: spec.col_shift as u32,
            const_u: spec.const_u as u32,
            const_y: spec.const_y as u32,
            c_factor: spec.c_factor as u32,
            feedthrough: match spec.feedthrough {
                FeedThrough::None => 0,
                FeedThrough::Constant => 1,
                FeedThrough::Varying => 2,
            },
            r: data.r as u32,
            l: data.l as u32,
            m: data.m as u32,
            size: spec.size as u32,
            ..Default::default()
        }
    }

    /// The signal buffers (bindings 0–2). Zero-length signals (r = 0) get a
    /// one-element buffer: bindings must not be empty.
    fn signals(&self, data: &KernelData) -> [wgpu::Buffer; 3] {
        let mk = |v: &[f64], label: &str| {
            let mut bytes = to_bytes(v, self.precision);
            if bytes.is_empty() {
                bytes = vec![0; 16];
            }
            self.ctx.upload(label, &bytes, wgpu::BufferUsages::STORAGE)
        };
        [mk(&data.u, "u"), mk(&data.y, "y"), mk(&data.mu, "mu")]
    }

    /// One dispatch: binds `signals`, `params` and `extra` (bindings 4…),
    /// runs `family` over `groups`, copies binding `out_binding`'s buffer
    /// (`out_bytes` long) back and returns its values.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        family: Family,
        signals: &[wgpu::Buffer; 3],
        params: Params,
        extra: &[&wgpu::Buffer],
        out: &wgpu::Buffer,
        out_bytes: u64,
        groups: (u32, u32),
    ) -> Result<Vec<f64>> {
        self.run_many(family, signals, &[params], extra, out, out_bytes, groups)
    }

    /// Dispatches `family` once per entry of `params`, in order (each a
    /// usage scope of its own, so each sees the writes of the one before),
    /// then copies `out` back once and returns its values.
    #[allow(clippy::too_many_arguments)]
    fn run_many(
        &self,
        family: Family,
        signals: &[wgpu::Buffer; 3],
        params: &[Params],
        extra: &[&wgpu::Buffer],
        out: &wgpu::Buffer,
        out_bytes: u64,
        groups: (u32, u32),
    ) -> Result<Vec<f64>> {
        let ctx = &self.ctx;
        let (gx, gy) = groups;
        if gx > ctx.max_workgroups || gy > ctx.max_workgroups {
            return Err(Error::Gpu(format!("dispatch of {gx}×{gy} workgroups exceeds the adapter's {} per dimension", ctx.max_workgroups)));
        }
        let scope_oom = ctx.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let scope_val = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = ctx.pipeline(family, self.precision);
        let layout = pipeline.get_bind_group_layout(0);
        for batch in params.chunks(PRIMAL_DISPATCHES_PER_SUBMIT) {
            let binds: Vec<wgpu::BindGroup> = batch
                .iter()
                .map(|p| {
                    let uniform = ctx.upload("params", bytemuck::bytes_of(p), wgpu::BufferUsages::UNIFORM);
                    let mut entries = vec![
                        wgpu::BindGroupEntry { binding: 0, resource: signals[0].as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: signals[1].as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: signals[2].as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: uniform.as_entire_binding() },
                    ];
                    for (i, b) in extra.iter().enumerate() {
                        entries.push(wgpu::BindGroupEntry { binding: 4 + i as u32, resource: b.as_entire_binding() });
                    }
                    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("lpvsid kernel"),
                        layout: &layout,
                        entries: &entries,
                    })
                })
                .collect();
            let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("lpvsid kernel") });
            {
                let mut pass =
                    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("lpvsid kernel"), timestamp_writes: None });
                pass.set_pipeline(pipeline);
                for bind in &binds {
                    pass.set_bind_group(0, bind, &[]);
                    pass.dispatch_workgroups(gx, gy, 1);
                }
            }
            ctx.queue.submit(Some(encoder.finish()));
        }
        let staging = ctx.buffer(out_bytes, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("lpvsid readback") });
        encoder.copy_buffer_to_buffer(out, 0, &staging, 0, out_bytes);
        ctx.queue.submit(Some(encoder.finish()));
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..out_bytes).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu(format!("waiting for the {family:?} kernel: {e}")))?;
        if let Some(e) = pollster::block_on(scope_val.pop()) {
            return Err(Error::Gpu(format!("{family:?} kernel: {e}")));
        }
        if let Some(e) = pollster::block_on(scope_oom.pop()) {
            return Err(Error::Gpu(format!("{family:?} kernel: {e}")));
        }
        let mapped = rx.recv().map_err(|_| Error::Gpu(format!("{family:?} kernel: the mapping callback never ran")))?;
        if let Some(e) = ctx.take_uncaptured() {
            return Err(Error::Gpu(format!("{family:?} kernel: the device failed: {e}")));
        }
        mapped.map_err(|e| Error::Gpu(format!("mapping the {family:?} result: {e}")))?;
        let values = {
            let view =
                staging.slice(..out_bytes).get_mapped_range().map_err(|e| Error::Gpu(format!("reading the {family:?} result: {e}")))?;
            from_bytes(&view, self.precision)
        };
        staging.unmap();
        ctx.give_back([staging]);
        Ok(values)
    }

    /// Rows per band so that one band's output fits the binding limit.
    fn band_rows(&self, ncols: usize) -> Result<usize> {
        let per_row = (ncols.max(1) as u64) * self.precision.bytes();
        let rows = self.ctx.binding_limit() / per_row;
        if rows == 0 {
            return Err(Error::Gpu(format!(
                "one kernel row of {ncols} columns exceeds the binding limit of {} bytes",
                self.ctx.binding_limit()
            )));
        }
        Ok(rows.min(u32::MAX as u64) as usize)
    }

    fn bands(&self, data: &KernelData, spec: &KernelSpec, rows: RowSet<'_>, cols: Range<usize>) -> Result<Mat<f64>> {
        data.check(spec)?;
        let nrows = rows.len();
        let ncols = cols.len();
        let mut out = Mat::zeros(nrows, ncols);
        if nrows == 0 || ncols == 0 {
            return Ok(out);
        }
        let signals = self.signals(data);
        let band = self.band_rows(ncols)?;
        let mut start = 0;
        while start < nrows {
            let count = band.min(nrows - start);
            let mut p = Self::params(spec, data);
            p.col0 = cols.start as u32;
            p.nrows = count as u32;
            p.ncols = ncols as u32;
            let bytes = (count * ncols) as u64 * self.precision.bytes();
            let outbuf = self.ctx.buffer(bytes, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
            let groups = ((count as u32).div_ceil(16), (ncols as u32).div_ceil(16));
            let values = match rows {
                RowSet::Range(r) => {
                    p.row0 = (r.start + start) as u32;
                    self.run(Family::Gram, &signals, p, &[&outbuf], &outbuf, bytes, groups)
                }
                RowSet::List(list) => {
                    let idx: Vec<u32> = list[start..start + count].iter().map(|&a| a as u32).collect();
                    let rowbuf = self.ctx.upload("rows", bytemuck::cast_slice(&idx), wgpu::BufferUsages::STORAGE);
                    self.run(Family::GramRows, &signals, p, &[&outbuf, &rowbuf], &outbuf, bytes, groups)
                }
            };
            self.ctx.give_back([outbuf]);
            let values = values?;
            for j in 0..ncols {
                for i in 0..count {
                    out[(start + i, j)] = values[j * count + i];
                }
            }
            start += count;
        }
        Ok(out)
    }
}

#[derive(Clone, Copy)]
enum RowSet<'a> {
    Range(&'a Range<usize>),
    List(&'a [usize]),
}

impl RowSet<'_> {
    fn len(&self) -> usize {
        match self {
            RowSet::Range(r) => r.len(),
            RowSet::List(l) => l.len(),
        }
    }
}

impl KernelBackend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu-{} ({})", self.precision.name(), self.ctx.info.name)
    }

    fn gram(&self, data: &KernelData, spec: &KernelSpec, rows: Range<usize>, cols: Range<usize>) -> Result<Mat<f64>> {
        check_range("rows", &rows, spec.size)?;
        check_range("columns", &cols, spec.size)?;
        self.bands(data, spec, RowSet::Range(&rows), cols)
    }

    fn gram_rows(&self, data: &KernelData, spec: &KernelSpec, rows: &[usize], cols: Range<usize>) -> Result<Mat<f64>> {
        check_range("columns", &cols, spec.size)?;
        check_rows(rows, spec.size)?;
        self.bands(data, spec, RowSet::List(rows), cols)
    }

    fn apply(&self, data: &KernelData, spec: &KernelSpec, alpha: MatRef<'_, f64>) -> Result<Mat<f64>> {
        data.check(spec)?;
        let n = spec.size;
        if alpha.ncols() != n {
            return Err(Error::dims("kernel product: alpha", format!("{n} columns"), alpha.ncols()));
        }
        let k = alpha.nrows();
        let mut out = Mat::zeros(k, n);
        if k == 0 {
            return Ok(out);
        }
        let signals = self.signals(data);
        // alpha[:, a-band] and out[:, column band] must each fit one binding:
        // band the summed index a and the columns, and add the a-bands here.
        let per = k as u64 * self.precision.bytes();
        let band = (self.ctx.binding_limit() / per).min(u32::MAX as u64) as usize;
        if band == 0 {
            return Err(Error::Gpu(format!(
                "one column of alpha ({k} rows) exceeds the binding limit of {} bytes",
                self.ctx.binding_limit()
            )));
        }
        let mut a0 = 0;
        while a0 < n {
            let acount = band.min(n - a0).min(APPLY_MAX_ROWS);
            let flat: Vec<f64> = (0..k).flat_map(|i| (a0..a0 + acount).map(move |a| alpha[(i, a)])).collect();
            let alpha_buf = self.ctx.upload("alpha", &to_bytes(&flat, self.precision), wgpu::BufferUsages::STORAGE);
            let mut start = 0;
            while start < n {
                let count = band.min(n - start);
                let mut p = Self::params(spec, data);
                p.row0 = a0 as u32;
                p.nrows = acount as u32;
                p.col0 = start as u32;
                p.ncols = count as u32;
                p.krows = k as u32;
                let bytes = (k * count) as u64 * self.precision.bytes();
                let outbuf = self.ctx.buffer(bytes, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
                let groups = ((count as u32).div_ceil(64), (k as u32).div_ceil(8));
                let values = self.run(Family::Apply, &signals, p, &[&alpha_buf, &outbuf], &outbuf, bytes, groups);
                self.ctx.give_back([outbuf]);
                let values = values?;
                for i in 0..k {
                    for j in 0..count {
                        out[(i, start + j)] += values[i * count + j];
                    }
                }
                start += count;
            }
            a0 += acount;
        }
        Ok(out)
    }

    /// On the device in f64 (`shaders/primal_gram.wgsl`); an f32 backend
    /// uses the CPU f64 reference, since a Gram matrix in f32 loses the
    /// squared condition number of the regressor.
    fn primal_gram(&self, data: &KernelData, layout: &PrimalLayout, cols: Range<usize>) -> Result<Mat<f64>> {
        if self.precision != Precision::F64 {
            return primal_gram_cpu(data, layout, cols);
        }
        layout.check(data, &cols)?;
        let rows = layout.rows();
        let mut out = Mat::zeros(rows, rows);
        if rows == 0 || cols.is_empty() {
            return Ok(out);
        }
        let bytes = (rows * rows) as u64 * 8;
        if bytes > self.ctx.binding_limit() {
            return Err(Error::Gpu(format!(
                "the primal Gram of {rows} rows ({bytes} bytes) exceeds the binding limit of {} bytes; use the CPU backend",
                self.ctx.binding_limit()
            )));
        }
        let groups = (rows as u32).div_ceil(16);
        if groups > self.ctx.max_workgroups {
            return Err(Error::Gpu(format!(
                "a primal Gram of {rows} rows needs {groups} workgroups per dimension, more than the adapter's {}",
                self.ctx.max_workgroups
            )));
        }
        let signals = self.signals(data);
        let descbuf = self.ctx.upload("primal rows", bytemuck::cast_slice(&layout.desc), wgpu::BufferUsages::STORAGE);
        let outbuf = self.ctx.upload("primal gram", &vec![0u8; bytes as usize], wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let base = Params {
            r: data.r as u32,
            l: data.l as u32,
            m: data.m as u32,
            nrows: rows as u32,
            krows: layout.stride as u32,
            ..Default::default()
        };
        let params: Vec<Params> = cols
            .clone()
            .step_by(PRIMAL_CHUNK)
            .map(|c0| Params { col0: c0 as u32, ncols: (PRIMAL_CHUNK.min(cols.end - c0)) as u32, ..base })
            .collect();
        let values = self.run_many(Family::PrimalGram, &signals, &params, &[&outbuf, &descbuf], &outbuf, bytes, (groups, groups))?;
        for j in 0..rows {
            for i in 0..rows {
                out[(i, j)] = values[j * rows + i];
            }
        }
        Ok(out)
    }

    fn scheduling_products(&self, data: &KernelData, starts: &[usize], depth: usize) -> Result<Vec<Mat<f64>>> {
        crate::kernel::check_products(data, starts, depth)?;
        let k = starts.len();
        if k == 0 || depth == 0 {
            return Ok(vec![Mat::zeros(k, k); depth]);
        }
        let bytes = (depth * k * k) as u64 * self.precision.bytes();
        if bytes > self.ctx.binding_limit() {
            return Err(Error::Gpu(format!(
                "Θ's {depth} blocks of {k}×{k} ({bytes} bytes) exceed the binding limit of {} bytes; use the CPU backend",
                self.ctx.binding_limit()
            )));
        }
        let signals = self.signals(data);
        let idx: Vec<u32> = starts.iter().map(|&s| s as u32).collect();
        let startbuf = self.ctx.upload("starts", bytemuck::cast_slice(&idx), wgpu::BufferUsages::STORAGE);
        let outbuf = self.ctx.buffer(bytes, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let p = Params {
            window: depth as u32,
            m: data.m as u32,
            r: data.r as u32,
            l: data.l as u32,
            nrows: k as u32,
            ncols: k as u32,
            ..Default::default()
        };
        let groups = ((k as u32).div_ceil(16), (k as u32).div_ceil(16));
        let values = self.run(Family::Theta, &signals, p, &[&outbuf, &startbuf], &outbuf, bytes, groups);
        self.ctx.give_back([outbuf]);
        let values = values?;
        Ok((0..depth).map(|j| Mat::from_fn(k, k, |a, b| values[(j * k + b) * k + a])).collect())
    }
}

pub use crate::kernel::{BackendChoice, SelectedBackend};

/// Smallest kernel (Ñ) for which `auto` tries the GPU: below it the CPU
/// builds the kernel in well under 0.3 s (BENCHMARKS.md), less than opening a
/// device and moving the data costs.
pub const AUTO_GPU_MIN_SIZE: usize = 4000;

/// Runs `f` with the process's standard error sent to /dev/null: Vulkan
/// loaders and drivers print to it while they are probed (Mesa's
/// "XDG_RUNTIME_DIR is invalid or not set"), which a user reads as a
/// failure of a run that then goes on without a device.
#[cfg(unix)]
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> T {
    use std::io::Write;
    let _ = std::io::stderr().flush();
    // SAFETY: plain file-descriptor calls; fd 2 is restored before returning.
    let saved = unsafe { libc::dup(2) };
    let null = std::fs::OpenOptions::new().write(true).open("/dev/null");
    let redirected = match (&null, saved >= 0) {
        (Ok(file), true) => unsafe { libc::dup2(std::os::unix::io::AsRawFd::as_raw_fd(file), 2) >= 0 },
        _ => false,
    };
    let out = f();
    if redirected {
        let _ = std::io::stderr().flush();
        unsafe {
            libc::dup2(saved, 2);
        }
    }
    if saved >= 0 {
        unsafe {
            libc::close(saved);
        }
    }
    out
}

#[cfg(not(unix))]
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> T {
    f()
}

/// Estimated CPU seconds of an identification below which `auto` does not
/// even probe for a device: opening one, compiling the pipelines and moving
/// the data cost about that much.
pub const AUTO_GPU_MIN_SECONDS: f64 = 2.0;

/// Picks the backend for work the planner estimates at `estimated_seconds`
/// on the CPU ([`crate::identify::plan`]). `auto` probes Vulkan, without
/// printing anything, only for large work, and takes a device only when it
/// is a hardware one with f64 shaders.
pub fn select_backend_for(choice: BackendChoice, estimated_seconds: f64) -> Result<SelectedBackend> {
    if choice != BackendChoice::Auto {
        return select_backend(choice, 0);
    }
    let cpu = |why: String| SelectedBackend { backend: Box::new(crate::kernel::CpuBackend), reason: format!("cpu-f64 ({why})") };
    if !(estimated_seconds >= AUTO_GPU_MIN_SECONDS) {
        return Ok(cpu(format!("auto: about {estimated_seconds:.2} s of work, too little to pay for a device")));
    }
    match quiet_stderr(GpuContext::new) {
        Ok(ctx) if ctx.is_software() => Ok(cpu(format!("auto: the only adapter, '{}', is a software one", ctx.adapter_name()))),
        Ok(ctx) if !ctx.supports_f64() => Ok(cpu(format!("auto: the adapter '{}' has no f64 shaders", ctx.adapter_name()))),
        Ok(ctx) => {
            let gpu = GpuBackend::new(Arc::new(ctx), None)?;
            let reason = format!("{} (auto: about {estimated_seconds:.1} s of work on the CPU)", gpu.name());
            Ok(SelectedBackend { backend: Box::new(gpu), reason })
        }
        Err(e) => Ok(cpu(format!("auto: {e}"))),
    }
}

/// Picks the kernel backend for a kernel of `kernel_size` columns.
pub fn select_backend(choice: BackendChoice, kernel_size: usize) -> Result<SelectedBackend> {
    let cpu = |why: String| SelectedBackend { backend: Box::new(crate::kernel::CpuBackend), reason: format!("cpu-f64 ({why})") };
    match choice {
        BackendChoice::Cpu => Ok(cpu("asked for".into())),
        BackendChoice::Gpu => {
            let gpu = GpuBackend::new(Arc::new(GpuContext::new()?), None)?;
            let reason = format!("{} (asked for)", gpu.name());
            Ok(SelectedBackend { backend: Box::new(gpu), reason })
        }
        BackendChoice::Auto => {
            if kernel_size < AUTO_GPU_MIN_SIZE {
                return Ok(cpu(format!("auto: Ñ = {kernel_size} < {AUTO_GPU_MIN_SIZE}, too small to pay for a device")));
            }
            match quiet_stderr(GpuContext::new) {
                Ok(ctx) if ctx.is_software() => Ok(cpu(format!("auto: the only adapter, '{}', is a software one", ctx.adapter_name()))),
                Ok(ctx) => {
                    let gpu = GpuBackend::new(Arc::new(ctx), None)?;
                    let reason = format!("{} (auto: Ñ = {kernel_size})", gpu.name());
                    Ok(SelectedBackend { backend: Box::new(gpu), reason })
                }
                Err(e) => Ok(cpu(format!("auto: {e}"))),
            }
        }
    }
}
