//! The inputs of a fuzz run: real files (the seeds), changed the ways files get damaged or
//! hand-edited: bits flipped, cut short, ranges dropped or repeated, numbers replaced by extreme
//! ones, binary fields overwritten with huge sizes, two seeds spliced. Input `i` of a run is a
//! pure function of (run seed, parser, i), so any input can be made again from its index.

/// The simulator's reproducible generator, with the one draw the damage needs.
pub use pixelnav_sim::appearance::SplitMix64 as Rng;

pub trait Below {
    /// Uniform in `0..n` (0 when `n` is 0).
    fn below(&mut self, n: usize) -> usize;
}

impl Below for Rng {
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
}

/// The generator of input `index` of parser `parser` in the run seeded `seed`.
pub fn input_rng(seed: u64, parser: &str, index: u64) -> Rng {
    let name = parser.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x1000_0000_01B3)
    });
    let mut r = Rng(seed ^ name ^ index.wrapping_mul(0x2545_F491_4F6C_DD1D));
    r.next_u64();
    r
}

/// Numbers that break parsers: signs, limits of the integer types, overflow, non-finite floats.
const EXTREME_NUMBERS: [&str; 14] = [
    "0",
    "-1",
    "-0",
    "1e308",
    "-1e308",
    "1e-320",
    "NaN",
    "inf",
    "-inf",
    "255",
    "65536",
    "4294967295",
    "18446744073709551616",
    "99999999999999999999999999",
];

/// Bytes that are syntax in the formats read (TOML, YAML, JSON, CSV, JPEG markers).
const SYNTAX_BYTES: [u8; 20] = [
    0, 0xFF, 0x7F, 0x80, b'-', b'.', b'\n', b'"', b'\'', b'[', b']', b'{', b'}', b',', b':', b'=',
    b'#', b' ', 0xD8, 0xD9,
];

/// Binary values that make a length or count field huge or negative.
const EXTREME_WORDS: [u64; 6] = [0, 1, u32::MAX as u64, u64::MAX, 1 << 31, 1 << 40];

/// Changes `data` in place by one to four damages; `other` is another seed to splice with.
pub fn mutate(data: &mut Vec<u8>, other: &[u8], rng: &mut Rng) {
    for _ in 0..1 + rng.below(4) {
        damage(data, other, rng);
    }
}

fn damage(data: &mut Vec<u8>, other: &[u8], rng: &mut Rng) {
    let n = data.len();
    match rng.below(10) {
        0 if n > 0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(n);
                data[i] ^= 1 << rng.below(8);
            }
        }
        1 if n > 0 => {
            let i = rng.below(n);
            data[i] = SYNTAX_BYTES[rng.below(SYNTAX_BYTES.len())];
        }
        2 => data.truncate(rng.below(n + 1)),
        3 if n > 0 => {
            let (a, b) = range(n, rng);
            data.drain(a..b);
        }
        4 if n > 0 => {
            // A repeated range, up to a large file: "huge sizes" of text and binary alike.
            let (a, b) = range(n, rng);
            let most = if rng.below(8) == 0 { 4096 } else { 4 };
            let times = 1 + rng.below(most);
            let piece = data[a..b].repeat(times.min((1 << 20) / (b - a).max(1)));
            let at = rng.below(n + 1);
            data.splice(at..at, piece);
        }
        5 => {
            let at = rng.below(n + 1);
            let len = 1 + rng.below(16);
            let bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            data.splice(at..at, bytes);
        }
        6 => replace_number(data, rng),
        7 if n >= 8 => {
            let word = EXTREME_WORDS[rng.below(EXTREME_WORDS.len())].to_le_bytes();
            let width = if rng.below(2) == 0 { 4 } else { 8 };
            let at = rng.below(n - width + 1);
            data[at..at + width].copy_from_slice(&word[..width]);
        }
        8 if !other.is_empty() => {
            let cut = rng.below(n + 1);
            let from = rng.below(other.len());
            data.truncate(cut);
            data.extend_from_slice(&other[from..]);
        }
        _ => {
            if n > 0 {
                let i = rng.below(n);
                data[i] = rng.next_u64() as u8;
            }
        }
    }
}

/// A non-empty range of `0..n` (n > 0), short most of the time.
fn range(n: usize, rng: &mut Rng) -> (usize, usize) {
    let a = rng.below(n);
    let max = if rng.below(4) == 0 {
        n - a
    } else {
        (n - a).min(32)
    };
    (a, a + 1 + rng.below(max))
}

/// Replaces one decimal number of a text with an extreme one.
fn replace_number(data: &mut Vec<u8>, rng: &mut Rng) {
    let starts: Vec<usize> = (0..data.len())
        .filter(|&i| data[i].is_ascii_digit() && (i == 0 || !data[i - 1].is_ascii_digit()))
        .collect();
    if starts.is_empty() {
        return;
    }
    let a = starts[rng.below(starts.len())];
    let b = (a..data.len())
        .find(|&i| !(data[i].is_ascii_digit() || data[i] == b'.' || data[i] == b'e'))
        .unwrap_or(data.len());
    let with = EXTREME_NUMBERS[rng.below(EXTREME_NUMBERS.len())].as_bytes();
    data.splice(a..b, with.iter().copied());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_input_is_made_again_from_its_index_and_inputs_differ() {
        let seed = b"name = \"w\"\nsize = [1.5, 20]\n".to_vec();
        let make = |i: u64| {
            let mut d = seed.clone();
            mutate(&mut d, b"other", &mut input_rng(7, "world", i));
            d
        };
        assert_eq!(make(3), make(3));
        let distinct: std::collections::HashSet<Vec<u8>> = (0..200).map(make).collect();
        assert!(distinct.len() > 150, "{} distinct of 200", distinct.len());
        // Every kind of damage happens: cut short, grown, and a number replaced.
        assert!((0..200).map(make).any(|d| d.len() < seed.len()));
        assert!((0..200).map(make).any(|d| d.len() > seed.len()));
        assert!((0..200).map(make).any(|d| {
            let t = String::from_utf8_lossy(&d).into_owned();
            EXTREME_NUMBERS[3..].iter().any(|x| t.contains(x))
        }));
    }
}
