//! Per-invocation memory of the kernel, from naga's IR of the generated WGSL.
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
//! Compile-time constants and pointers take no room. It is an upper bound of what a compiler
//! must keep: it reuses no variable's room and keeps every value in full.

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
        match &fi[h].ty {
            naga::proc::TypeResolution::Handle(t) => match self.module.types[*t].inner {
                TypeInner::Pointer { .. } | TypeInner::ValuePointer { .. } => 0,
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

/// The memory of the simulation kernel for models of `n_revolute` revolute joints.
pub fn kernel_memory(n_revolute: usize) -> Result<MemoryReport, String> {
    let shape = super::shader::KernelShape::new(n_revolute).map_err(|e| e.0)?;
    let source = super::shader::kernel_source(shape).map_err(|e| e.0)?;
    analyze(&source, super::shader::ENTRY_POINT)
}
