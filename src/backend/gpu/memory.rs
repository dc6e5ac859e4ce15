//! Per-invocation memory and floating-point operations of the kernel, from naga's IR of the
//! generated WGSL.
//!
//! A real GPU keeps about 1 KB per thread in registers (255 32-bit registers on NVIDIA); what a
//! kernel holds beyond that spills to local memory. The figure here is the most bytes one
//! invocation holds at once, in naga's layout (WGSL alignment padding included):
//!
//! - `private`: every `var<private>` global (the kernel has none: its stages pass explicit
//!   inputs and outputs);
//! - `function`: the peak over the program points of the deepest call chain from the entry point
//!   of what is held there: in each function on the chain, all its `var` locals (for the whole
//!   function, whatever their scope) and every value computed and still to be used (naga's
//!   expressions by the sizes of their types, live from where they are evaluated to their last
//!   use, through the end of a loop for values used inside it), and at a call, the callee's
//!   peak on top.
//!
//! Compile-time constants, pointers and struct or array members of values (views of them) take
//! no room. It is an upper bound of what a compiler must keep: it reuses no variable's room and
//! keeps every value in full.

use naga::proc::Layouter;
use naga::valid::{Capabilities, FunctionInfo, ModuleInfo, ValidationFlags, Validator};
use naga::{Block, Expression, Function, Handle, Module, Statement, TypeInner};
use std::collections::HashMap;
use std::fmt;

/// The memory of one entry point.
#[derive(Clone, Debug)]
pub struct MemoryReport {
    pub entry_point: String,
    /// Bytes of `var<private>` globals.
    pub private_bytes: u32,
    /// Peak bytes of function memory and live values along the deepest call chain.
    pub function_bytes: u32,
    /// That chain, from the entry point: each function and what it holds at the call below it
    /// (at its own peak for the last).
    pub deepest_path: Vec<(String, u32)>,
}

impl MemoryReport {
    /// Private plus function memory per invocation [bytes].
    pub fn total(&self) -> u32 {
        self.private_bytes + self.function_bytes
    }
}

impl fmt::Display for MemoryReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} bytes per invocation ({} private, {} function memory and live values along {})",
            self.total(),
            self.private_bytes,
            self.function_bytes,
            self.deepest_path
                .iter()
                .map(|(n, b)| format!("{n} {b}"))
                .collect::<Vec<_>>()
                .join(" > ")
        )
    }
}

/// The operands of an expression.
fn operands(e: &Expression, out: &mut Vec<Handle<Expression>>) {
    use Expression as E;
    match e {
        E::Compose { components, .. } => out.extend(components),
        E::Access { base, index } => out.extend([*base, *index]),
        E::AccessIndex { base, .. } => out.push(*base),
        E::Splat { value, .. } => out.push(*value),
        E::Swizzle { vector, .. } => out.push(*vector),
        E::Load { pointer } => out.push(*pointer),
        E::Unary { expr, .. } => out.push(*expr),
        E::Binary { left, right, .. } => out.extend([*left, *right]),
        E::Select {
            condition,
            accept,
            reject,
        } => out.extend([*condition, *accept, *reject]),
        E::Derivative { expr, .. } => out.push(*expr),
        E::Relational { argument, .. } => out.push(*argument),
        E::Math {
            arg,
            arg1,
            arg2,
            arg3,
            ..
        } => {
            out.push(*arg);
            out.extend(arg1.iter().chain(arg2).chain(arg3));
        }
        E::As { expr, .. } => out.push(*expr),
        E::ArrayLength(x) => out.push(*x),
        E::ImageSample {
            image,
            sampler,
            coordinate,
            array_index,
            depth_ref,
            ..
        } => {
            out.extend([*image, *sampler, *coordinate]);
            out.extend(array_index.iter().chain(depth_ref));
        }
        E::ImageLoad {
            image,
            coordinate,
            array_index,
            sample,
            level,
        } => {
            out.extend([*image, *coordinate]);
            out.extend(array_index.iter().chain(sample).chain(level));
        }
        _ => {}
    }
}

fn is_composite(inner: &TypeInner) -> bool {
    matches!(inner, TypeInner::Struct { .. } | TypeInner::Array { .. })
}

/// Uses and definitions of one function's expressions over its statements in program order.
struct Walk {
    def: Vec<Option<usize>>,
    uses: Vec<Vec<usize>>,
    /// (position, callee, its result).
    calls: Vec<(usize, Handle<Function>, Option<Handle<Expression>>)>,
    /// (first, last) positions of each loop.
    loops: Vec<(usize, usize)>,
    position: usize,
}

impl Walk {
    fn use_at(&mut self, h: Handle<Expression>) {
        let p = self.position;
        self.uses[h.index()].push(p);
    }

    fn block(&mut self, f: &Function, b: &Block) {
        for s in b.iter() {
            self.position += 1;
            match s {
                Statement::Emit(range) => {
                    for h in range.clone() {
                        self.def[h.index()] = Some(self.position);
                        let mut ops = Vec::new();
                        operands(&f.expressions[h], &mut ops);
                        for o in ops {
                            self.use_at(o);
                        }
                    }
                }
                Statement::Block(inner) => self.block(f, inner),
                Statement::If {
                    condition,
                    accept,
                    reject,
                } => {
                    self.use_at(*condition);
                    self.block(f, accept);
                    self.block(f, reject);
                }
                Statement::Switch { selector, cases } => {
                    self.use_at(*selector);
                    for c in cases {
                        self.block(f, &c.body);
                    }
                }
                Statement::Loop {
                    body,
                    continuing,
                    break_if,
                } => {
                    let first = self.position;
                    self.block(f, body);
                    self.block(f, continuing);
                    if let Some(b) = break_if {
                        self.use_at(*b);
                    }
                    self.loops.push((first, self.position));
                }
                Statement::Return { value: Some(v) } => self.use_at(*v),
                Statement::Store { pointer, value } => {
                    self.use_at(*pointer);
                    self.use_at(*value);
                }
                Statement::Call {
                    function,
                    arguments,
                    result,
                } => {
                    for a in arguments {
                        self.use_at(*a);
                    }
                    if let Some(r) = result {
                        self.def[r.index()] = Some(self.position);
                    }
                    self.calls.push((self.position, *function, *result));
                }
                Statement::Atomic {
                    pointer,
                    value,
                    result,
                    ..
                } => {
                    self.use_at(*pointer);
                    self.use_at(*value);
                    if let Some(r) = result {
                        self.def[r.index()] = Some(self.position);
                    }
                }
                Statement::WorkGroupUniformLoad { pointer, result } => {
                    self.use_at(*pointer);
                    self.def[result.index()] = Some(self.position);
                }
                _ => {}
            }
        }
    }
}

/// A function's peak and the chain that reaches it.
type Peak = (u32, Vec<(String, u32)>);

struct Analysis<'a> {
    module: &'a Module,
    info: ModuleInfo,
    layouter: Layouter,
    memo: HashMap<Handle<Function>, Peak>,
}

impl Analysis<'_> {
    fn value_size(&self, fi: &FunctionInfo, f: &Function, h: Handle<Expression>) -> u32 {
        use Expression as E;
        match f.expressions[h] {
            // Immediates, and pointers to variables (their room counts with the variable).
            E::Literal(_)
            | E::Constant(_)
            | E::Override(_)
            | E::ZeroValue(_)
            | E::FunctionArgument(_)
            | E::GlobalVariable(_)
            | E::LocalVariable(_) => return 0,
            _ => {}
        }
        let composite_view = matches!(f.expressions[h], E::Access { .. } | E::AccessIndex { .. });
        match &fi[h].ty {
            naga::proc::TypeResolution::Handle(t) => match &self.module.types[*t].inner {
                TypeInner::Pointer { .. } | TypeInner::ValuePointer { .. } => 0,
                // A member or element of a value that is itself a struct or an array is a view
                // of that value, not a copy.
                inner if composite_view && is_composite(inner) => 0,
                _ => self.layouter[*t].size,
            },
            naga::proc::TypeResolution::Value(inner) => match inner {
                TypeInner::Pointer { .. } | TypeInner::ValuePointer { .. } => 0,
                other => other.size(self.module.to_ctx()),
            },
        }
    }

    /// The peak of function `f` (with what it calls) and the chain that reaches it.
    fn peak(&mut self, name: String, f: &Function, fi: &FunctionInfo) -> Peak {
        let n = f.expressions.len();
        let mut w = Walk {
            def: vec![None; n],
            uses: vec![Vec::new(); n],
            calls: Vec::new(),
            loops: Vec::new(),
            position: 0,
        };
        w.block(f, &f.body);
        let end = w.position + 1;
        // Live range of each value: from its definition to its last use, through the end of
        // every loop it is used in but defined before.
        let mut delta = vec![0i64; end + 2];
        for (i, (h, _)) in f.expressions.iter().enumerate() {
            let Some(d) = w.def[i] else { continue };
            let size = self.value_size(fi, f, h);
            if size == 0 {
                continue;
            }
            let mut last = w.uses[i].iter().copied().max().unwrap_or(d).max(d);
            for &(first, loop_end) in &w.loops {
                if d < first && w.uses[i].iter().any(|&u| u > first && u <= loop_end) {
                    last = last.max(loop_end);
                }
            }
            delta[d] += size as i64;
            delta[last + 1] -= size as i64;
        }
        let mut live = vec![0u32; end + 1];
        let mut run = 0i64;
        for (p, l) in live.iter_mut().enumerate() {
            run += delta[p];
            *l = run as u32;
        }
        let locals: u32 = f
            .local_variables
            .iter()
            .map(|(_, v)| self.layouter[v.ty].size)
            .sum();
        let mut best = (locals + live.iter().copied().max().unwrap_or(0), Vec::new());
        let mut best_here = best.0;
        for &(p, callee, result) in &w.calls {
            let below = match self.memo.get(&callee) {
                Some(v) => v.clone(),
                None => {
                    let func = &self.module.functions[callee];
                    let v = self.peak(
                        func.name.clone().unwrap_or_default(),
                        func,
                        &self.info[callee].clone(),
                    );
                    self.memo.insert(callee, v.clone());
                    v
                }
            };
            // The call's result is built by the callee: not counted twice.
            let result_size = result.map_or(0, |r| self.value_size(fi, f, r));
            let here = locals + live[p] - result_size.min(live[p]);
            if here + below.0 > best.0 {
                best = (here + below.0, below.1);
                best_here = here;
            }
        }
        let mut path = vec![(name, best_here)];
        path.extend(best.1);
        (best.0, path)
    }
}

/// The memory of entry point `entry` of a WGSL module.
pub fn analyze(source: &str, entry: &str) -> Result<MemoryReport, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let info = Validator::new(ValidationFlags::all(), Capabilities::all())
        .validate(&module)
        .map_err(|e| e.emit_to_string(source))?;
    let mut layouter = Layouter::default();
    layouter
        .update(module.to_ctx())
        .map_err(|e| format!("layout: {e:?}"))?;
    let private_bytes = module
        .global_variables
        .iter()
        .filter(|(_, g)| g.space == naga::AddressSpace::Private)
        .map(|(_, g)| layouter[g.ty].size)
        .sum();
    let (index, ep) = module
        .entry_points
        .iter()
        .enumerate()
        .find(|(_, e)| e.name == entry)
        .ok_or_else(|| format!("no entry point {entry}"))?;
    let ep_info = info.get_entry_point(index).clone();
    let mut a = Analysis {
        module: &module,
        info,
        layouter,
        memo: HashMap::new(),
    };
    let (function_bytes, deepest_path) = a.peak(entry.to_string(), &ep.function, &ep_info);
    Ok(MemoryReport {
        entry_point: entry.to_string(),
        private_bytes,
        function_bytes,
        deepest_path,
    })
}

/// The memory of the simulation kernel of the plain push (no optional feature) for models of
/// `n_revolute` revolute joints, as a GPU runs it.
pub fn kernel_memory(n_revolute: usize) -> Result<MemoryReport, String> {
    kernel_memory_with(n_revolute, super::shader::Features::NONE)
}

/// The memory of the simulation kernel with the optional features `features`, as a GPU runs it
/// (the robot model read in place).
pub fn kernel_memory_with(
    n_revolute: usize,
    features: super::shader::Features,
) -> Result<MemoryReport, String> {
    kernel_memory_of(super::shader::KernelShape::with_features(
        n_revolute, features,
    ))
}

/// The memory of the simulation kernel of `shape` (or why it does not generate).
pub fn kernel_memory_of(
    shape: Result<super::shader::KernelShape, super::shader::ShaderError>,
) -> Result<MemoryReport, String> {
    let source = super::shader::kernel_source(shape.map_err(|e| e.0)?).map_err(|e| e.0)?;
    analyze(&source, super::shader::ENTRY_POINT)
}

/// Floating-point operations of the kernel's functions, counted from naga's IR: an f32 add,
/// subtract, multiply or divide per component (a 3x3 matrix times a vector: 15, times a
/// matrix: 45), a dot product of n components 2n - 1, a cross product 9, a length 2n,
/// a square root, transcendental or fused multiply-add 1 each; calls add their callee's count,
/// and a real loop its body's times `loop_trips` (the kernel's only loops inside a step are
/// the condition check's Jacobi sweeps). Both sides of every branch count.
pub fn function_flops(source: &str, loop_trips: u64) -> Result<Vec<(String, u64)>, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let info = Validator::new(ValidationFlags::all(), Capabilities::all())
        .validate(&module)
        .map_err(|e| e.emit_to_string(source))?;
    let mut memo: HashMap<Handle<Function>, u64> = HashMap::new();
    let mut out = Vec::new();
    for (h, f) in module.functions.iter() {
        let n = flops_of(&module, &info, h, &mut memo, loop_trips);
        out.push((f.name.clone().unwrap_or_default(), n));
    }
    Ok(out)
}

fn components(inner: &TypeInner) -> (u64, u64) {
    match inner {
        TypeInner::Scalar(s) if s.kind == naga::ScalarKind::Float => (1, 1),
        TypeInner::Vector { size, scalar } if scalar.kind == naga::ScalarKind::Float => {
            (*size as u64, 1)
        }
        TypeInner::Matrix { columns, rows, .. } => (*columns as u64, *rows as u64),
        _ => (0, 0),
    }
}

fn flops_of(
    module: &Module,
    info: &ModuleInfo,
    h: Handle<Function>,
    memo: &mut HashMap<Handle<Function>, u64>,
    trips: u64,
) -> u64 {
    if let Some(n) = memo.get(&h) {
        return *n;
    }
    let f = &module.functions[h];
    let fi = &info[h];
    let n = block_flops(module, info, f, fi, &f.body, memo, trips);
    memo.insert(h, n);
    n
}

fn expression_flops(
    module: &Module,
    f: &Function,
    fi: &FunctionInfo,
    e: Handle<Expression>,
) -> u64 {
    use naga::{BinaryOperator as B, MathFunction as M};
    let ty = |h: Handle<Expression>| fi[h].ty.inner_with(&module.types).clone();
    match &f.expressions[e] {
        Expression::Binary { op, left, right } => {
            if !matches!(op, B::Add | B::Subtract | B::Multiply | B::Divide) {
                return 0;
            }
            let (l, r) = (ty(*left), ty(*right));
            match (&l, &r, op) {
                // matrix * vector, vector * matrix, matrix * matrix
                (
                    TypeInner::Matrix { columns, rows, .. },
                    TypeInner::Vector { .. },
                    B::Multiply,
                ) => (*rows as u64) * (2 * *columns as u64 - 1),
                (
                    TypeInner::Vector { size, .. },
                    TypeInner::Matrix { columns, .. },
                    B::Multiply,
                ) => (*columns as u64) * (2 * *size as u64 - 1),
                (
                    TypeInner::Matrix {
                        columns: c1,
                        rows: r1,
                        ..
                    },
                    TypeInner::Matrix { columns: c2, .. },
                    B::Multiply,
                ) => (*r1 as u64) * (*c2 as u64) * (2 * *c1 as u64 - 1),
                _ => {
                    let (a, b) = components(&ty(e));
                    a * b
                }
            }
        }
        Expression::Unary {
            op: naga::UnaryOperator::Negate,
            ..
        } => 0,
        Expression::Math { fun, arg, .. } => {
            let (n, _) = components(&ty(*arg));
            match fun {
                M::Dot => 2 * n - 1,
                M::Cross => 9,
                M::Length => 2 * n,
                M::Distance => 3 * n,
                M::Normalize => 3 * n + 1,
                M::Outer => {
                    let (a, b) = components(&ty(e));
                    a * b
                }
                M::Sqrt
                | M::InverseSqrt
                | M::Sin
                | M::Cos
                | M::Tan
                | M::Atan
                | M::Atan2
                | M::Asin
                | M::Acos
                | M::Exp
                | M::Exp2
                | M::Log
                | M::Log2
                | M::Pow
                | M::Fma => {
                    let (a, b) = components(&ty(e));
                    a * b
                }
                _ => 0,
            }
        }
        _ => 0,
    }
}

fn block_flops(
    module: &Module,
    info: &ModuleInfo,
    f: &Function,
    fi: &FunctionInfo,
    b: &Block,
    memo: &mut HashMap<Handle<Function>, u64>,
    trips: u64,
) -> u64 {
    let mut n = 0;
    for s in b.iter() {
        n += match s {
            Statement::Emit(range) => range
                .clone()
                .map(|e| expression_flops(module, f, fi, e))
                .sum(),
            Statement::Block(inner) => block_flops(module, info, f, fi, inner, memo, trips),
            Statement::If { accept, reject, .. } => {
                block_flops(module, info, f, fi, accept, memo, trips)
                    + block_flops(module, info, f, fi, reject, memo, trips)
            }
            Statement::Switch { cases, .. } => cases
                .iter()
                .map(|c| block_flops(module, info, f, fi, &c.body, memo, trips))
                .sum(),
            Statement::Loop {
                body, continuing, ..
            } => {
                trips
                    * (block_flops(module, info, f, fi, body, memo, trips)
                        + block_flops(module, info, f, fi, continuing, memo, trips))
            }
            Statement::Call { function, .. } => flops_of(module, info, *function, memo, trips),
            _ => 0,
        };
    }
    n
}

/// The floating-point operations of the stage functions of the plain push's kernel for
/// `n_revolute` revolute joints (see [`function_flops`]; the condition check's sweeps counted
/// JACOBI_SWEEPS times).
pub fn kernel_flops(n_revolute: usize) -> Result<Vec<(String, u64)>, String> {
    let shape =
        super::shader::KernelShape::with_features(n_revolute, super::shader::Features::NONE)
            .map_err(|e| e.0)?;
    let source = super::shader::kernel_source(shape).map_err(|e| e.0)?;
    function_flops(&source, super::budget::CONDITION_CHECK_ITERATIONS)
}

/// Floating-point operations of one step per controller (model_based, prismatic, passive), for
/// `n_revolute` revolute joints, with control every step and the condition check every
/// `condition_every` steps, the reference of a dispatch spread over `steps_per_dispatch` steps.
pub fn step_flops(
    n_revolute: usize,
    condition_every: u64,
    steps_per_dispatch: u64,
) -> Result<[u64; 3], String> {
    let f = kernel_flops(n_revolute)?;
    let get = |name: &str| {
        f.iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| *c)
            .ok_or_else(|| format!("no function {name}"))
    };
    let (step, mb, pr, cond) = (
        get("step_once")?,
        get("model_based")?,
        get("prismatic")?,
        get("condition_number")?,
    );
    // step_once holds both controllers and one condition check; the kinematics and the
    // dispatch's reference are the entry point's.
    let common = step - mb - pr - cond
        + cond / condition_every.max(1)
        + get("kinematics")?
        + get("reference")? / steps_per_dispatch.max(1);
    // The passive controller skips the Jacobians where no check is due.
    let passive = common - get("generalized_jacobian")?
        + get("generalized_jacobian")? / condition_every.max(1);
    Ok([common + mb, common + pr, passive])
}
