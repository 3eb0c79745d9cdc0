//! sin and cos of a layer's feature arguments at once, for the inverse pass (docs/math.md,
//! "LieFlow flow and window bounds"): a branch-free range reduction and polynomials over a whole
//! block of arguments, which the compiler can vectorise, instead of one libm call per feature.

/// The largest |x| the reduction takes; beyond it (or for NaN) libm's `sin_cos` is used. With
/// |k| below 2^20 the products k P1 and k P2 are exact.
const REDUCTION_LIMIT: f64 = 1_048_576.0;

/// pi / 2 as P1 + P2 + P3: P1 and P2 carry at most 33 significant bits each, so k P1 and k P2 are exact
/// for |k| < 2^20 (Cody and Waite's reduction).
const P1: f64 = 1.570_796_326_734_125_6; // 0x1.921fb544p+0
const P2: f64 = 6.077_100_506_303_966e-11; // 0x1.0b4611a6p-34
const P3: f64 = 2.022_266_248_795_950_6e-21;

/// 1.5 2^52: adding and subtracting it rounds a double below 2^51 in magnitude to an integer.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// (-1)^k / (2k + 1)! for k = 1..=8: sin r = r + r^3 (S1 + r^2 (S2 + ...)); the first term left
/// out, r^19 / 19!, is below 1e-19 for |r| <= pi / 4.
const SIN: [f64; 8] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];

/// (-1)^k / (2k)! for k = 1..=9: cos r = 1 + r^2 (C1 + r^2 (C2 + ...)); the first term left out,
/// r^20 / 20!, is below 1e-20 for |r| <= pi / 4.
const COS: [f64; 9] = [
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
    -1.0 / 6_402_373_705_728_000.0,
];

/// sin and cos of x for |x| <= [`REDUCTION_LIMIT`] (finite): x = k pi/2 + r with |r| <= pi/4
/// (a little more from rounding), then the quadrant k mod 4 swaps and signs the polynomials.
/// Branch-free (the quadrant is read off the bits of the rounded k and applied with bit masks),
/// so that a loop over a block of arguments vectorises.
#[inline(always)]
fn reduced(x: f64) -> (f64, f64) {
    let shifted = x * std::f64::consts::FRAC_2_PI + ROUND;
    let k = shifted - ROUND;
    // shifted is 2^52 + 2^51 + k with a unit last place, so its low bits are k mod 4 (2^51 is a
    // multiple of 4; k >= -2^20).
    let quadrant = shifted.to_bits();
    let r = ((x - k * P1) - k * P2) - k * P3;
    let r2 = r * r;
    let mut s = SIN[7];
    for c in SIN[..7].iter().rev() {
        s = s * r2 + c;
    }
    let sin = (r + r * r2 * s).to_bits();
    let mut c = COS[8];
    for coefficient in COS[..8].iter().rev() {
        c = c * r2 + coefficient;
    }
    let cos = (1.0 + r2 * c).to_bits();
    // Quadrants 0..3: (sin, cos), (cos, -sin), (-sin, -cos), (-cos, sin).
    let swap = (quadrant & 1).wrapping_neg();
    let sign_sin = (quadrant & 2) << 62;
    let sign_cos = (quadrant.wrapping_add(1) & 2) << 62;
    (
        f64::from_bits(((sin & !swap) | (cos & swap)) ^ sign_sin),
        f64::from_bits(((cos & !swap) | (sin & swap)) ^ sign_cos),
    )
}

/// sin and cos of each of the first `count` entries of `args` into `sin` and `cos`: the
/// polynomial path where every argument is within [`REDUCTION_LIMIT`], libm otherwise (a large
/// or non-finite argument, which libm turns into NaN where it must).
#[inline]
pub(super) fn sin_cos_block<const M: usize>(
    args: &[f64; M],
    count: usize,
    sin: &mut [f64; M],
    cos: &mut [f64; M],
) {
    let count = count.min(M);
    let block = args[..count]
        .iter()
        .zip(&mut sin[..count])
        .zip(&mut cos[..count]);
    if args[..count].iter().all(|x| x.abs() <= REDUCTION_LIMIT) {
        for ((x, s), c) in block {
            (*s, *c) = reduced(*x);
        }
    } else {
        for ((x, s), c) in block {
            (*s, *c) = x.sin_cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against libm: within 2 units in the last place of 1 (absolute 4.5e-16) on 200,000
    /// arguments in [-200, 200] and near multiples of pi / 2, within 1e-9 absolute up to the
    /// reduction limit, and libm's own values beyond it and for NaN and infinities.
    #[test]
    fn block_sin_cos_agrees_with_libm() {
        let mut state = 7u64;
        let mut uniform = move |lo: f64, hi: f64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
        };
        let mut worst: f64 = 0.0;
        for round in 0..4000 {
            let mut args = [0.0; 50];
            for (i, a) in args.iter_mut().enumerate() {
                *a = match (round + i) % 3 {
                    0 => uniform(-200.0, 200.0),
                    1 => {
                        (uniform(-100.0, 100.0).round()) * std::f64::consts::FRAC_PI_2
                            + uniform(-1e-6, 1e-6)
                    }
                    _ => uniform(-1.0, 1.0),
                };
            }
            let (mut s, mut c) = ([0.0; 50], [0.0; 50]);
            sin_cos_block(&args, 50, &mut s, &mut c);
            for ((x, s), c) in args.iter().zip(&s).zip(&c) {
                let (ls, lc) = x.sin_cos();
                worst = worst.max((s - ls).abs()).max((c - lc).abs());
            }
        }
        assert!(worst <= 4.5e-16, "worst {worst:e}");
        let mut far = [0.0; 8];
        for (i, a) in far.iter_mut().enumerate() {
            *a = uniform(-REDUCTION_LIMIT, REDUCTION_LIMIT) * if i == 0 { 1.0 } else { 0.5 };
        }
        let (mut s, mut c) = ([0.0; 8], [0.0; 8]);
        sin_cos_block(&far, 8, &mut s, &mut c);
        for ((x, s), c) in far.iter().zip(&s).zip(&c) {
            let (ls, lc) = x.sin_cos();
            assert!((s - ls).abs() < 1e-9 && (c - lc).abs() < 1e-9, "{x}");
        }
        for odd in [2.0 * REDUCTION_LIMIT, f64::NAN, f64::INFINITY, -1e300] {
            let args = [0.5, odd];
            let (mut s, mut c) = ([0.0; 2], [0.0; 2]);
            sin_cos_block(&args, 2, &mut s, &mut c);
            let (ls, lc) = odd.sin_cos();
            assert!(s[1].to_bits() == ls.to_bits() && c[1].to_bits() == lc.to_bits());
            assert_eq!((s[0], c[0]), 0.5f64.sin_cos());
        }
    }
}
