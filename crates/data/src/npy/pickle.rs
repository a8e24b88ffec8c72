//! The pickle of a numpy object array (dtype `O`), read without running anything: a stack
//! machine that knows the opcodes numpy's pickles use (protocols 2 to 5) and exactly the
//! callables of numpy's array layout (`_reconstruct`, `ndarray`, `dtype`, `_frombuffer`, and
//! `_codecs.encode`, which protocol 2 uses for bytes). Any other global, opcode or state is an
//! error. Memory is bounded by the stream length given by the caller.

use std::collections::HashMap;
use std::io::Read;

use super::{NpyArray, NpyData, fortran_to_c};

type Res<T> = std::result::Result<T, String>;

/// The callables a numpy array pickle may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Callable {
    /// `numpy.core.multiarray._reconstruct` (numpy 2: `numpy._core.multiarray`).
    Reconstruct,
    /// `numpy.ndarray`, the class passed to `_reconstruct`.
    Ndarray,
    /// `numpy.dtype`.
    Dtype,
    /// `numpy.core.numeric._frombuffer` (protocol 5).
    FromBuffer,
    /// `_codecs.encode(str, 'latin1')`: how protocol 2 stores bytes.
    Encode,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    U1,
    F4,
    F8,
    Object,
}

#[derive(Debug, Clone, Copy)]
struct Dtype {
    kind: Kind,
    big_endian: bool,
}

/// An ndarray being reconstructed: `_reconstruct` makes it empty, `BUILD` fills it.
struct Array {
    shape: Vec<usize>,
    dtype: Dtype,
    fortran: bool,
    data: Option<Payload>,
}

#[derive(Clone, Copy)]
enum Payload {
    /// Index into [`Heap::bytes`].
    Raw(usize),
    /// Index into [`Heap::lists`].
    Objects(usize),
}

/// Python values. Containers and objects live in the [`Heap`] and are referred to by index,
/// so the memo and the stack share one object as in Python (`BUILD` and `APPENDS` change it in
/// place), and nothing is dropped recursively however deep a crafted pickle nests.
#[derive(Debug, Clone, Copy)]
enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Bytes(usize),
    Str(usize),
    Tuple(usize),
    List(usize),
    Callable(Callable),
    Dtype(usize),
    Array(usize),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "a bool",
            Value::Int(_) => "an int",
            Value::Float(_) => "a float",
            Value::Bytes(_) => "bytes",
            Value::Str(_) => "a str",
            Value::Tuple(_) => "a tuple",
            Value::List(_) => "a list",
            Value::Callable(_) => "a numpy callable",
            Value::Dtype(_) => "a dtype",
            Value::Array(_) => "an ndarray",
        }
    }
}

#[derive(Default)]
struct Heap {
    bytes: Vec<Vec<u8>>,
    strs: Vec<String>,
    tuples: Vec<Vec<Value>>,
    lists: Vec<Vec<Value>>,
    dtypes: Vec<Dtype>,
    arrays: Vec<Array>,
}

/// What one opcode leaves behind.
enum Step {
    /// A value for the stack.
    Push(Value),
    /// Nothing (the opcode changed the stack, the memo or a value in place).
    Nothing,
    /// `STOP`: the end of the pickle.
    Stop,
}

struct Machine<'r, R> {
    r: &'r mut R,
    /// Bytes left in the stream: no length field may ask for more.
    left: u64,
    pos: u64,
    stack: Vec<Value>,
    marks: Vec<usize>,
    memo: HashMap<u32, Value>,
    heap: Heap,
}

/// Reads the pickled object array from `r` (at most `limit` bytes).
pub(super) fn read_object_array(r: &mut impl Read, limit: u64) -> Res<NpyArray> {
    let mut m = Machine {
        r,
        left: limit,
        pos: 0,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        heap: Heap::default(),
    };
    m.run()?;
    let top = match (m.stack.pop(), m.stack.is_empty()) {
        (Some(v), true) => v,
        (None, _) => return Err("empty pickle".into()),
        (Some(_), false) => return Err("pickle leaves more than one value".into()),
    };
    let mut heap = m.heap;
    let Value::Array(top) = top else {
        return Err(format!("the pickle holds {}, not an ndarray", top.kind()));
    };
    let (shape, dtype, fortran, data) = {
        let a = &heap.arrays[top];
        (a.shape.clone(), a.dtype, a.fortran, a.data)
    };
    if dtype.kind != Kind::Object {
        return Err("the pickle holds a numeric array where an object array was declared".into());
    }
    let Some(Payload::Objects(list)) = data else {
        return Err("object array without its list of elements".into());
    };
    let n = count(&shape)?;
    let list = std::mem::take(&mut heap.lists[list]);
    if list.len() != n {
        return Err(format!(
            "object array of shape {shape:?} lists {} elements",
            list.len()
        ));
    }
    // `np.array(maps, dtype=object)` with maps of one size makes an object array of plain
    // numbers (`shape` is then `[N, H, W]`): read as f64, as numpy's own `astype` would.
    let number = |v: &Value| match *v {
        Value::Float(x) => Some(x),
        Value::Int(x) => Some(x as f64),
        _ => None,
    };
    if !list.is_empty() && list.iter().all(|v| number(v).is_some()) {
        let mut values: Vec<f64> = list.iter().filter_map(number).collect();
        if fortran {
            values = fortran_to_c(&shape, &values);
        }
        return Ok(NpyArray {
            shape,
            data: NpyData::F64(values),
        });
    }
    let mut items = Vec::with_capacity(n);
    for (i, v) in list.iter().enumerate() {
        let Value::Array(a) = *v else {
            return Err(format!("element {i} is {}, not a numpy array", v.kind()));
        };
        items.push(numeric(&mut heap, a).map_err(|e| format!("element {i}: {e}"))?);
    }
    if fortran {
        items = fortran_to_c(&shape, &items);
    }
    Ok(NpyArray {
        shape,
        data: NpyData::Objects(items),
    })
}

fn count(shape: &[usize]) -> Res<usize> {
    shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| format!("shape {shape:?} is too large"))
}

/// Decodes a numeric element, taking its bytes out of the heap (freed once decoded).
fn numeric(heap: &mut Heap, a: usize) -> Res<NpyArray> {
    let a = &heap.arrays[a];
    let size = match a.dtype.kind {
        Kind::U1 => 1,
        Kind::F4 => 4,
        Kind::F8 => 8,
        Kind::Object => return Err("nested object arrays are not supported".into()),
    };
    let Some(Payload::Raw(raw)) = a.data else {
        return Err("array without data".into());
    };
    let (shape, fortran, be) = (a.shape.clone(), a.fortran, a.dtype.big_endian);
    let raw = std::mem::take(&mut heap.bytes[raw]);
    let n = count(&shape)?;
    if n.checked_mul(size) != Some(raw.len()) {
        return Err(format!(
            "shape {shape:?} needs {} bytes, the pickle has {}",
            n.saturating_mul(size),
            raw.len()
        ));
    }
    let data = match size {
        1 => NpyData::U8(raw),
        4 => NpyData::F32(
            raw.chunks_exact(4)
                .map(|c| {
                    let b = [c[0], c[1], c[2], c[3]];
                    if be {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    }
                })
                .collect(),
        ),
        _ => NpyData::F64(
            raw.chunks_exact(8)
                .map(|c| {
                    let b: [u8; 8] = c.try_into().unwrap_or_default();
                    if be {
                        f64::from_be_bytes(b)
                    } else {
                        f64::from_le_bytes(b)
                    }
                })
                .collect(),
        ),
    };
    let data = match (fortran, data) {
        (true, NpyData::U8(v)) => NpyData::U8(fortran_to_c(&shape, &v)),
        (true, NpyData::F32(v)) => NpyData::F32(fortran_to_c(&shape, &v)),
        (true, NpyData::F64(v)) => NpyData::F64(fortran_to_c(&shape, &v)),
        (_, d) => d,
    };
    Ok(NpyArray { shape, data })
}

impl<R: Read> Machine<'_, R> {
    fn err<T>(&self, msg: impl std::fmt::Display) -> Res<T> {
        Err(format!("at byte {}: {msg}", self.pos))
    }

    fn bytes(&mut self, n: u64) -> Res<Vec<u8>> {
        if n > self.left {
            return self.err(format!("a length of {n} bytes runs past the end"));
        }
        let mut buf = vec![0u8; n as usize];
        self.r
            .read_exact(&mut buf)
            .map_err(|e| format!("at byte {}: {e}", self.pos))?;
        self.left -= n;
        self.pos += n;
        Ok(buf)
    }

    fn array<const N: usize>(&mut self) -> Res<[u8; N]> {
        let v = self.bytes(N as u64)?;
        let mut a = [0u8; N];
        a.copy_from_slice(&v);
        Ok(a)
    }

    fn u8(&mut self) -> Res<u8> {
        Ok(self.array::<1>()?[0])
    }

    fn u32(&mut self) -> Res<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Res<u64> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    /// A newline-terminated line of `GLOBAL` (module or name; short in any real pickle).
    fn line(&mut self) -> Res<String> {
        let mut out = Vec::new();
        loop {
            match self.u8()? {
                b'\n' => break,
                b if out.len() < 256 => out.push(b),
                _ => return self.err("GLOBAL name longer than 256 bytes"),
            }
        }
        String::from_utf8(out).or_else(|_| self.err("GLOBAL name is not UTF-8"))
    }

    fn text(&mut self, n: u64) -> Res<Value> {
        let b = self.bytes(n)?;
        match String::from_utf8(b) {
            Ok(s) => {
                self.heap.strs.push(s);
                Ok(Value::Str(self.heap.strs.len() - 1))
            }
            Err(_) => self.err("string is not UTF-8"),
        }
    }

    fn new_bytes(&mut self, b: Vec<u8>) -> Value {
        self.heap.bytes.push(b);
        Value::Bytes(self.heap.bytes.len() - 1)
    }

    fn new_tuple(&mut self, items: Vec<Value>) -> Value {
        self.heap.tuples.push(items);
        Value::Tuple(self.heap.tuples.len() - 1)
    }

    fn new_list(&mut self, items: Vec<Value>) -> Value {
        self.heap.lists.push(items);
        Value::List(self.heap.lists.len() - 1)
    }

    fn new_array(&mut self, a: Array) -> Value {
        self.heap.arrays.push(a);
        Value::Array(self.heap.arrays.len() - 1)
    }

    fn str_of(&self, v: Value) -> Option<&str> {
        match v {
            Value::Str(i) => Some(&self.heap.strs[i]),
            _ => None,
        }
    }

    /// The bottom of the current MARK frame: nothing below it may be popped.
    fn floor(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    /// The top of the stack within the current MARK frame (as Python's unpickler sees it).
    fn top(&self) -> Option<Value> {
        (self.stack.len() > self.floor()).then(|| self.stack[self.stack.len() - 1])
    }

    fn pop(&mut self) -> Res<Value> {
        if self.stack.len() <= self.floor() {
            return self.err("stack underflow");
        }
        match self.stack.pop() {
            Some(v) => Ok(v),
            None => self.err("stack underflow"),
        }
    }

    fn pop_mark(&mut self) -> Res<Vec<Value>> {
        let Some(m) = self.marks.pop() else {
            return self.err("no MARK");
        };
        Ok(self.stack.split_off(m))
    }

    fn memo_get(&mut self, k: u32) -> Res<()> {
        match self.memo.get(&k) {
            Some(&v) => {
                self.stack.push(v);
                Ok(())
            }
            None => self.err(format!("memo {k} is not set")),
        }
    }

    fn memo_put(&mut self, k: u32) -> Res<()> {
        match self.top() {
            Some(v) => {
                self.memo.insert(k, v);
                Ok(())
            }
            None => self.err("memoize with an empty stack"),
        }
    }

    fn run(&mut self) -> Res<()> {
        loop {
            let at = self.pos;
            let op = self.u8()?;
            match self.step(op, at)? {
                Step::Push(v) => self.stack.push(v),
                Step::Nothing => {}
                Step::Stop => return Ok(()),
            }
        }
    }

    /// Runs one opcode `op` read at byte `at`, by family: each family's reader answers `None`
    /// for an opcode that is not its own.
    fn step(&mut self, op: u8, at: u64) -> Res<Step> {
        if let Some(v) = self.scalar(op)? {
            return Ok(Step::Push(v));
        }
        if let Some(v) = self.text_or_bytes(op)? {
            return Ok(Step::Push(v));
        }
        if let Some(s) = self.container(op)? {
            return Ok(s);
        }
        if self.memo_op(op)? {
            return Ok(Step::Nothing);
        }
        if let Some(s) = self.object(op)? {
            return Ok(s);
        }
        match op {
            0x80 => {
                let p = self.u8()?;
                if !(2..=5).contains(&p) {
                    return self.err(format!("pickle protocol {p} (numpy writes 2 to 5)"));
                }
                Ok(Step::Nothing)
            }
            // FRAME: a length hint for buffered readers.
            0x95 => {
                self.u64()?;
                Ok(Step::Nothing)
            }
            b'.' => Ok(Step::Stop),
            b'(' => {
                self.marks.push(self.stack.len());
                Ok(Step::Nothing)
            }
            0x81 | 0x92 => {
                self.err("NEWOBJ (a class instance) is not part of a numpy array pickle")
            }
            _ => {
                self.pos = at;
                self.err(format!(
                    "pickle opcode 0x{op:02x} is not one numpy arrays use; refusing the file"
                ))
            }
        }
    }

    /// None, booleans, integers and floats.
    fn scalar(&mut self, op: u8) -> Res<Option<Value>> {
        Ok(Some(match op {
            b'N' => Value::None,
            0x88 => Value::Bool(true),
            0x89 => Value::Bool(false),
            b'K' => Value::Int(self.u8()?.into()),
            // BINFLOAT: the elements of an object array that holds numbers, not arrays.
            b'G' => Value::Float(f64::from_be_bytes(self.array()?)),
            b'M' => Value::Int(u16::from_le_bytes(self.array()?).into()),
            b'J' => Value::Int(i32::from_le_bytes(self.array()?).into()),
            0x8a => {
                let n = self.u8()?;
                if n > 8 {
                    return self.err(format!("LONG1 of {n} bytes"));
                }
                let b = self.bytes(n.into())?;
                // Little-endian two's complement, sign-extended from the last byte.
                let fill = if b.last().is_some_and(|&x| x & 0x80 != 0) {
                    0xff
                } else {
                    0
                };
                let mut full = [fill; 8];
                full[..b.len()].copy_from_slice(&b);
                Value::Int(i64::from_le_bytes(full))
            }
            _ => return Ok(None),
        }))
    }

    /// Unicode strings and byte strings.
    fn text_or_bytes(&mut self, op: u8) -> Res<Option<Value>> {
        let n = match op {
            b'X' => {
                let n = self.u32()?;
                return self.text(n.into()).map(Some);
            }
            0x8c => {
                let n = self.u8()?;
                return self.text(n.into()).map(Some);
            }
            0x8d => {
                let n = self.u64()?;
                return self.text(n).map(Some);
            }
            // SHORT_BINBYTES, BINBYTES, BINBYTES8, BYTEARRAY8 (protocol 5, in-band buffers);
            // SHORT_BINSTRING, BINSTRING: Python 2 `str`, read as bytes (`encoding='latin1'`).
            b'C' | b'U' => u64::from(self.u8()?),
            b'B' => u64::from(self.u32()?),
            b'T' => {
                let n = i32::from_le_bytes(self.array()?);
                let Ok(n) = u64::try_from(n) else {
                    return self.err("negative BINSTRING length");
                };
                n
            }
            0x8e | 0x96 => self.u64()?,
            _ => return Ok(None),
        };
        let b = self.bytes(n)?;
        Ok(Some(self.new_bytes(b)))
    }

    /// Tuples and lists, and appending to a list.
    fn container(&mut self, op: u8) -> Res<Option<Step>> {
        let v = match op {
            b')' => self.new_tuple(Vec::new()),
            0x85..=0x87 => {
                let n = usize::from(op - 0x84);
                if self.stack.len() < self.floor() + n {
                    return self.err("stack underflow");
                }
                let items = self.stack.split_off(self.stack.len() - n);
                self.new_tuple(items)
            }
            b't' => {
                let items = self.pop_mark()?;
                self.new_tuple(items)
            }
            b']' => self.new_list(Vec::new()),
            b'l' => {
                let items = self.pop_mark()?;
                self.new_list(items)
            }
            b'a' | b'e' => {
                let items = if op == b'a' {
                    vec![self.pop()?]
                } else {
                    self.pop_mark()?
                };
                match self.top() {
                    Some(Value::List(l)) => self.heap.lists[l].extend(items),
                    _ => return self.err("APPEND to something that is not a list"),
                }
                return Ok(Some(Step::Nothing));
            }
            _ => return Ok(None),
        };
        Ok(Some(Step::Push(v)))
    }

    /// The memo's PUT and GET opcodes; `false` for any other opcode.
    fn memo_op(&mut self, op: u8) -> Res<bool> {
        match op {
            b'q' => {
                let k = self.u8()?;
                self.memo_put(k.into())?;
            }
            b'r' => {
                let k = self.u32()?;
                self.memo_put(k)?;
            }
            0x94 => {
                let k = u32::try_from(self.memo.len()).unwrap_or(u32::MAX);
                self.memo_put(k)?;
            }
            b'h' => {
                let k = self.u8()?;
                self.memo_get(k.into())?;
            }
            b'j' => {
                let k = self.u32()?;
                self.memo_get(k)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Globals, calls (`REDUCE`) and `BUILD`: where numpy's callables make the arrays.
    fn object(&mut self, op: u8) -> Res<Option<Step>> {
        let v = match op {
            b'c' => {
                let module = self.line()?;
                let name = self.line()?;
                self.global(&module, &name)?
            }
            0x93 => {
                let name = self.pop()?;
                let module = self.pop()?;
                match (self.str_of(module), self.str_of(name)) {
                    (Some(m), Some(n)) => self.global(m, n)?,
                    _ => return self.err("STACK_GLOBAL without two strings"),
                }
            }
            b'R' => {
                let args = self.pop()?;
                let f = self.pop()?;
                self.reduce(f, args)?
            }
            b'b' => {
                let state = self.pop()?;
                let Some(target) = self.top() else {
                    return self.err("BUILD with an empty stack");
                };
                self.build(target, state)?;
                return Ok(Some(Step::Nothing));
            }
            _ => return Ok(None),
        };
        Ok(Some(Step::Push(v)))
    }

    fn global(&self, module: &str, name: &str) -> Res<Value> {
        let c = match (module, name) {
            ("numpy.core.multiarray" | "numpy._core.multiarray", "_reconstruct") => {
                Callable::Reconstruct
            }
            ("numpy", "ndarray") => Callable::Ndarray,
            ("numpy", "dtype") => Callable::Dtype,
            ("numpy.core.numeric" | "numpy._core.numeric", "_frombuffer") => Callable::FromBuffer,
            ("_codecs", "encode") => Callable::Encode,
            _ => {
                return self.err(format!(
                    "global {module}.{name} is not part of a numpy array pickle; refusing the file"
                ));
            }
        };
        Ok(Value::Callable(c))
    }

    fn reduce(&mut self, f: Value, args: Value) -> Res<Value> {
        let (Value::Callable(f), Value::Tuple(t)) = (f, args) else {
            return self.err(format!("REDUCE of {} with {}", f.kind(), args.kind()));
        };
        let args = self.heap.tuples[t].clone();
        match (f, &args[..]) {
            (Callable::Reconstruct, [Value::Callable(Callable::Ndarray), _, _]) => Ok(self
                .new_array(Array {
                    shape: vec![0],
                    dtype: Dtype {
                        kind: Kind::U1,
                        big_endian: false,
                    },
                    fortran: false,
                    data: None,
                })),
            (Callable::Dtype, [Value::Str(name), ..]) => {
                let kind = match self.heap.strs[*name].as_str() {
                    "u1" => Kind::U1,
                    "f4" => Kind::F4,
                    "f8" => Kind::F8,
                    "O" | "O4" | "O8" => Kind::Object,
                    other => {
                        return self.err(format!(
                            "dtype {other:?} is not supported (u1, f4, f8 and objects are)"
                        ));
                    }
                };
                self.heap.dtypes.push(Dtype {
                    kind,
                    big_endian: false,
                });
                Ok(Value::Dtype(self.heap.dtypes.len() - 1))
            }
            (Callable::Encode, [Value::Str(s), Value::Str(enc)])
                if matches!(self.heap.strs[*enc].as_str(), "latin1" | "latin-1") =>
            {
                let bytes = self.heap.strs[*s]
                    .chars()
                    .map(|c| u8::try_from(u32::from(c)).ok())
                    .collect::<Option<Vec<u8>>>();
                match bytes {
                    Some(b) => Ok(self.new_bytes(b)),
                    None => self.err("latin1 text with a character above U+00FF"),
                }
            }
            (
                Callable::FromBuffer,
                [
                    Value::Bytes(buf),
                    Value::Dtype(dt),
                    Value::Tuple(shape),
                    Value::Str(order),
                ],
            ) => {
                let fortran = match self.heap.strs[*order].as_str() {
                    "C" => false,
                    "F" => true,
                    o => return self.err(format!("_frombuffer order {o:?}")),
                };
                let shape = self.shape(*shape)?;
                let dtype = self.heap.dtypes[*dt];
                Ok(self.new_array(Array {
                    shape,
                    dtype,
                    fortran,
                    data: Some(Payload::Raw(*buf)),
                }))
            }
            _ => self.err(format!(
                "call {f:?} with arguments ({}) is not part of a numpy array pickle",
                args.iter().map(Value::kind).collect::<Vec<_>>().join(", ")
            )),
        }
    }

    fn shape(&self, t: usize) -> Res<Vec<usize>> {
        self.heap.tuples[t]
            .iter()
            .map(|d| match d {
                Value::Int(i) => usize::try_from(*i).or_else(|_| self.err("negative dimension")),
                v => self.err(format!("dimension is {}", v.kind())),
            })
            .collect()
    }

    fn build(&mut self, target: Value, state: Value) -> Res<()> {
        let Value::Tuple(t) = state else {
            return self.err(format!("BUILD state is {}", state.kind()));
        };
        let state = self.heap.tuples[t].clone();
        match target {
            // dtype.__setstate__((version, byteorder, subarray, names, fields, elsize, align, flags))
            Value::Dtype(dt) => {
                let big_endian = match state.get(1).and_then(|&v| self.str_of(v)) {
                    Some("<" | "|") => false,
                    Some(">") => true,
                    Some("=") => cfg!(target_endian = "big"),
                    _ => return self.err("dtype state without a byte order"),
                };
                self.heap.dtypes[dt].big_endian = big_endian;
                Ok(())
            }
            // ndarray.__setstate__(([version,] shape, dtype, is_fortran, data))
            Value::Array(a) => {
                let (shape, dt, fortran, raw) = match state[..] {
                    [Value::Int(_), s, d, f, raw] | [s, d, f, raw] => (s, d, f, raw),
                    _ => {
                        return self
                            .err("ndarray state is not (version, shape, dtype, fortran, data)");
                    }
                };
                let (Value::Tuple(shape), Value::Dtype(dt)) = (shape, dt) else {
                    return self.err("ndarray state without a shape and a dtype");
                };
                let fortran = match fortran {
                    Value::Bool(b) => b,
                    Value::Int(i @ (0 | 1)) => i == 1,
                    v => return self.err(format!("fortran flag is {}", v.kind())),
                };
                let data = match raw {
                    Value::Bytes(b) => Payload::Raw(b),
                    Value::List(l) => Payload::Objects(l),
                    v => return self.err(format!("ndarray data is {}", v.kind())),
                };
                let dtype = self.heap.dtypes[dt];
                if matches!(data, Payload::Objects(_)) != (dtype.kind == Kind::Object) {
                    return self.err("ndarray data does not match its dtype");
                }
                let shape = self.shape(shape)?;
                self.heap.arrays[a] = Array {
                    shape,
                    dtype,
                    fortran,
                    data: Some(data),
                };
                Ok(())
            }
            other => self.err(format!("BUILD of {}", other.kind())),
        }
    }
}
