//! Smoothing kernels W(r, h) with compact support 2h (paper eq 9, lambda = 2).
//!
//! Kernels are zero-sized types implementing [`Kernel`]; the hot loops take the kernel as a
//! generic parameter so that the choice is made once per stage, never per pair. The deck's
//! choice is the enum [`KernelKind`], dispatched once per step.

use nalgebra::SVector;
use std::f64::consts::PI;

/// Support radius in units of the smoothing length (paper eq 9: lambda = 2).
pub const SUPPORT_FACTOR: f64 = 2.0;

/// A smoothing kernel of dimension `D` with support `2 h`.
///
/// Implementations return, for a separation `r` (m) and smoothing length `h` (m), the kernel
/// value `W` (m^-D) and `F = (1/r) dW/dr` (m^-(D+2)), so that
/// `grad_a W_ab = F * (r_a - r_b)` (paper eq 12).
pub trait Kernel<const D: usize>: Copy + Send + Sync + 'static {
    /// Kernel value W(r, h) in m^-D, from `inv_h = 1/h` (1/m).
    fn value_inv(&self, r: f64, inv_h: f64) -> f64;

    /// `(1/r) dW/dr` in m^-(D+2) from `inv_h = 1/h`; finite at r = 0 for both kernels.
    fn gradient_factor_inv(&self, r: f64, inv_h: f64) -> f64;

    /// Both W and F from `inv_h = 1/h` (the hot loops use this or `gradient_factor_inv`).
    fn value_and_gradient_factor_inv(&self, r: f64, inv_h: f64) -> (f64, f64) {
        (self.value_inv(r, inv_h), self.gradient_factor_inv(r, inv_h))
    }

    /// [`Kernel::gradient_factor_inv`] written without branches (selects only, zero for
    /// `r >= 2h`), for the vectorised pair loops; the same value for every `r` in the support
    /// up to rounding.
    #[inline(always)]
    fn gradient_factor_inv_branchless(&self, r: f64, inv_h: f64) -> f64 {
        self.gradient_factor_inv(r, inv_h)
    }

    /// [`Kernel::value_and_gradient_factor_inv`] without branches (see
    /// [`Kernel::gradient_factor_inv_branchless`]).
    #[inline(always)]
    fn value_and_gradient_factor_inv_branchless(&self, r: f64, inv_h: f64) -> (f64, f64) {
        self.value_and_gradient_factor_inv(r, inv_h)
    }

    /// [`Kernel::gradient_factor_inv_branchless`] on the four lanes of `r` (m) for one `inv_h`
    /// (1/m), for the AVX2 pair loops: lane by lane bitwise the scalar form (the same
    /// operations in the same order, no FMA). This default evaluates the lanes one by one; the
    /// cubic spline and Wendland C2 (D = 2, 3) override it with vector code.
    ///
    /// # Safety
    /// The CPU must support AVX2. (No target feature of its own, so that `inline(always)`
    /// puts it into the AVX2 pair loops: called elsewhere, the intrinsics are calls.)
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn gradient_factor_inv_avx2(
        &self,
        r: std::arch::x86_64::__m256d,
        inv_h: f64,
    ) -> std::arch::x86_64::__m256d {
        // SAFETY: AVX2 is the contract.
        unsafe { default_gradient_factor_inv_avx2::<D, Self>(self, r, inv_h) }
    }

    /// [`Kernel::gradient_factor_inv_branchless`] in single precision (m^-(D+2)), for the
    /// measurement of f32 pair arithmetic (see `Simulation`'s precision benchmark).
    #[inline(always)]
    fn gradient_factor_inv_branchless_f32(&self, r: f32, inv_h: f32) -> f32 {
        self.gradient_factor_inv_branchless(r as f64, inv_h as f64) as f32
    }

    /// [`Kernel::gradient_factor_inv_branchless_f32`] on the eight f32 lanes of `r` (m) for one
    /// `inv_h` (1/m), for the mixed-precision AVX2 pair loop (session 14's experiment).
    /// This default evaluates the lanes one by one; Wendland C2 (D = 2, 3) overrides it with
    /// vector code.
    ///
    /// # Safety
    /// The CPU must support AVX2 (see [`Kernel::gradient_factor_inv_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn gradient_factor_inv_avx2_f32(
        &self,
        r: std::arch::x86_64::__m256,
        inv_h: f64,
    ) -> std::arch::x86_64::__m256 {
        use std::arch::x86_64::*;
        let mut rs = [0.0f32; 8];
        // SAFETY: AVX2 is the contract; 8 lanes into 8 floats.
        unsafe { _mm256_storeu_ps(rs.as_mut_ptr(), r) };
        let fw = rs.map(|r| self.gradient_factor_inv_branchless_f32(r, inv_h as f32));
        // SAFETY: as above.
        unsafe { _mm256_loadu_ps(fw.as_ptr()) }
    }

    /// Kernel value W(r, h) in m^-D.
    #[inline(always)]
    fn value(&self, r: f64, h: f64) -> f64 {
        self.value_inv(r, 1.0 / h)
    }

    /// `(1/r) dW/dr` in m^-(D+2); finite at r = 0 for both kernels.
    #[inline(always)]
    fn gradient_factor(&self, r: f64, h: f64) -> f64 {
        self.gradient_factor_inv(r, 1.0 / h)
    }

    /// `dW/dr` in m^-(D+1).
    fn derivative(&self, r: f64, h: f64) -> f64 {
        self.gradient_factor(r, h) * r
    }

    /// Both W and F at once.
    #[inline(always)]
    fn value_and_gradient_factor(&self, r: f64, h: f64) -> (f64, f64) {
        self.value_and_gradient_factor_inv(r, 1.0 / h)
    }

    /// `grad_a W(|r_ab|, h)` with `r_ab = r_a - r_b`, in m^-(D+1).
    fn gradient(&self, r_ab: &SVector<f64, D>, h: f64) -> SVector<f64, D> {
        r_ab * self.gradient_factor(r_ab.norm(), h)
    }
}

/// Which kernel a simulation uses (dispatched once per step to the generic code path).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KernelKind {
    /// Cubic B-spline of Monaghan & Lattanzio (paper section 3.1, used in the paper's cases).
    #[default]
    CubicSpline,
    /// Wendland C2 (Wendland 1995), support 2h.
    WendlandC2,
}

/// Cubic B-spline (Monaghan & Lattanzio 1985), support 2h:
///
/// `W = sigma_D / h^D * { 1 - 3/2 q^2 + 3/4 q^3   (0 <= q < 1)
///                        1/4 (2 - q)^3           (1 <= q < 2)
///                        0                       (q >= 2) }`, `q = r / h`,
///
/// `sigma_1 = 2/3`, `sigma_2 = 10 / (7 pi)`, `sigma_3 = 1 / pi`.
#[derive(Debug, Clone, Copy, Default)]
pub struct CubicSpline;

impl CubicSpline {
    /// Normalisation `sigma_D / h^D` from `1/h`.
    #[inline(always)]
    fn sigma<const D: usize>(ih: f64) -> f64 {
        match D {
            1 => 2.0 / 3.0 * ih,
            2 => 10.0 / (7.0 * PI) * ih * ih,
            _ => 1.0 / PI * ih * ih * ih,
        }
    }
}

impl<const D: usize> Kernel<D> for CubicSpline {
    #[inline(always)]
    fn value_inv(&self, r: f64, ih: f64) -> f64 {
        let q = r * ih;
        let s = Self::sigma::<D>(ih);
        if q < 1.0 {
            s * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        } else if q < 2.0 {
            let t = 2.0 - q;
            s * 0.25 * t * t * t
        } else {
            0.0
        }
    }

    #[inline(always)]
    fn gradient_factor_inv(&self, r: f64, ih: f64) -> f64 {
        let q = r * ih;
        let s = Self::sigma::<D>(ih) * ih * ih;
        if q < 1.0 {
            s * (-3.0 + 2.25 * q)
        } else if q < 2.0 {
            let t = 2.0 - q;
            -s * 0.75 * t * t / q
        } else {
            0.0
        }
    }

    #[inline(always)]
    fn value_and_gradient_factor_inv(&self, r: f64, ih: f64) -> (f64, f64) {
        let q = r * ih;
        let s = Self::sigma::<D>(ih);
        let inv_h2 = ih * ih;
        if q < 1.0 {
            (
                s * (1.0 - 1.5 * q * q + 0.75 * q * q * q),
                s * inv_h2 * (-3.0 + 2.25 * q),
            )
        } else if q < 2.0 {
            let t = 2.0 - q;
            (s * 0.25 * t * t * t, -s * inv_h2 * 0.75 * t * t / q)
        } else {
            (0.0, 0.0)
        }
    }

    #[inline(always)]
    fn gradient_factor_inv_branchless(&self, r: f64, ih: f64) -> f64 {
        let q = r * ih;
        let s = Self::sigma::<D>(ih) * ih * ih;
        let t = (2.0 - q).max(0.0);
        let inner = -3.0 + 2.25 * q;
        // q = 0 only takes the inner branch: the division is never used there.
        let outer = -0.75 * t * t / q;
        s * if q < 1.0 { inner } else { outer }
    }

    #[inline(always)]
    fn value_and_gradient_factor_inv_branchless(&self, r: f64, ih: f64) -> (f64, f64) {
        let q = r * ih;
        let s = Self::sigma::<D>(ih);
        let t = (2.0 - q).max(0.0);
        let near = q < 1.0;
        let w = if near {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else {
            0.25 * t * t * t
        };
        let f = if near {
            -3.0 + 2.25 * q
        } else {
            -0.75 * t * t / q
        };
        (s * w, s * ih * ih * f)
    }

    /// Eq 11's `(1/r) dW/dr` on four lanes: both pieces evaluated, the inner one selected for
    /// `q < 1`, as [`Kernel::gradient_factor_inv_branchless`] (`t = max(2 - q, 0)` makes the
    /// outer piece zero beyond the support).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn gradient_factor_inv_avx2(
        &self,
        r: std::arch::x86_64::__m256d,
        ih: f64,
    ) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::*;
        if D == 1 {
            // SAFETY: the contract.
            return unsafe { default_gradient_factor_inv_avx2::<D, Self>(self, r, ih) };
        }
        // SAFETY: AVX2 is the contract.
        unsafe {
            let q = _mm256_mul_pd(r, _mm256_set1_pd(ih));
            let s = _mm256_set1_pd(Self::sigma::<D>(ih) * ih * ih);
            let t = _mm256_max_pd(_mm256_sub_pd(_mm256_set1_pd(2.0), q), _mm256_setzero_pd());
            let inner = _mm256_add_pd(_mm256_set1_pd(-3.0), _mm256_mul_pd(_mm256_set1_pd(2.25), q));
            let outer = _mm256_div_pd(_mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(-0.75), t), t), q);
            let near = _mm256_cmp_pd::<_CMP_LT_OQ>(q, _mm256_set1_pd(1.0));
            _mm256_mul_pd(s, _mm256_blendv_pd(outer, inner, near))
        }
    }
}

/// The lane-by-lane default of [`Kernel::gradient_factor_inv_avx2`] (its trait default, and
/// the overrides' cases without vector code).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn default_gradient_factor_inv_avx2<const D: usize, K: Kernel<D>>(
    k: &K,
    r: std::arch::x86_64::__m256d,
    ih: f64,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let mut rs = [0.0f64; 4];
    // SAFETY: 4 f64 of stack; AVX2 is the contract.
    unsafe { _mm256_storeu_pd(rs.as_mut_ptr(), r) };
    let fw = rs.map(|r| k.gradient_factor_inv_branchless(r, ih));
    // SAFETY: as above.
    unsafe { _mm256_loadu_pd(fw.as_ptr()) }
}

/// Wendland C2 kernel (Wendland 1995) with support 2h, for D = 2 and 3:
///
/// `W = alpha_D / h^D * (1 - q/2)^4 (2 q + 1)` for `q = r/h < 2`, zero beyond,
///
/// `alpha_2 = 7 / (4 pi)`, `alpha_3 = 21 / (16 pi)`; `(1/r) dW/dr = -5 alpha_D / h^(D+2) (1 - q/2)^3`.
/// (For D = 1 the 1D Wendland C2 `(1 - q/2)^3 (3/2 q + 1)`, `alpha_1 = 3/4`, is used.)
#[derive(Debug, Clone, Copy, Default)]
pub struct WendlandC2;

impl<const D: usize> Kernel<D> for WendlandC2 {
    #[inline(always)]
    fn value_inv(&self, r: f64, ih: f64) -> f64 {
        let q = r * ih;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        match D {
            1 => 0.75 * ih * t * t * t * (1.5 * q + 1.0),
            2 => 7.0 / (4.0 * PI) * ih * ih * t * t * t * t * (2.0 * q + 1.0),
            _ => 21.0 / (16.0 * PI) * ih * ih * ih * t * t * t * t * (2.0 * q + 1.0),
        }
    }

    #[inline(always)]
    fn gradient_factor_inv(&self, r: f64, ih: f64) -> f64 {
        let q = r * ih;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        let ih2 = ih * ih;
        match D {
            // d/dq [t^3 (3/2 q + 1)] = -3 q t^2, so F = -(3/4)(3) t^2 / h^3.
            1 => -2.25 * ih2 * ih * t * t,
            2 => -5.0 * 7.0 / (4.0 * PI) * ih2 * ih2 * t * t * t,
            _ => -5.0 * 21.0 / (16.0 * PI) * ih2 * ih2 * ih * t * t * t,
        }
    }

    #[inline(always)]
    fn value_and_gradient_factor_inv(&self, r: f64, ih: f64) -> (f64, f64) {
        let q = r * ih;
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let t = 1.0 - 0.5 * q;
        let t3 = t * t * t;
        let a = match D {
            1 => {
                return (
                    <Self as Kernel<D>>::value_inv(self, r, ih),
                    <Self as Kernel<D>>::gradient_factor_inv(self, r, ih),
                )
            }
            2 => 7.0 / (4.0 * PI) * ih * ih,
            _ => 21.0 / (16.0 * PI) * ih * ih * ih,
        };
        (a * t3 * t * (2.0 * q + 1.0), -5.0 * a * t3 * ih * ih)
    }

    #[inline(always)]
    fn gradient_factor_inv_branchless(&self, r: f64, ih: f64) -> f64 {
        if D == 1 {
            return <Self as Kernel<D>>::gradient_factor_inv(self, r, ih);
        }
        let t = (1.0 - 0.5 * r * ih).max(0.0);
        let ih2 = ih * ih;
        let a = if D == 2 {
            -5.0 * 7.0 / (4.0 * PI) * ih2 * ih2
        } else {
            -5.0 * 21.0 / (16.0 * PI) * ih2 * ih2 * ih
        };
        a * t * t * t
    }

    #[inline(always)]
    fn gradient_factor_inv_branchless_f32(&self, r: f32, ih: f32) -> f32 {
        if D == 1 {
            return <Self as Kernel<D>>::gradient_factor_inv(self, r as f64, ih as f64) as f32;
        }
        let t = (1.0 - 0.5 * r * ih).max(0.0);
        let ih2 = ih * ih;
        let a = if D == 2 {
            (-5.0 * 7.0 / (4.0 * PI)) as f32 * ih2 * ih2
        } else {
            (-5.0 * 21.0 / (16.0 * PI)) as f32 * ih2 * ih2 * ih
        };
        a * t * t * t
    }

    #[inline(always)]
    fn value_and_gradient_factor_inv_branchless(&self, r: f64, ih: f64) -> (f64, f64) {
        if D == 1 {
            return <Self as Kernel<D>>::value_and_gradient_factor_inv(self, r, ih);
        }
        let q = r * ih;
        let t = (1.0 - 0.5 * q).max(0.0);
        let t3 = t * t * t;
        let a = if D == 2 {
            7.0 / (4.0 * PI) * ih * ih
        } else {
            21.0 / (16.0 * PI) * ih * ih * ih
        };
        (a * t3 * t * (2.0 * q + 1.0), -5.0 * a * t3 * ih * ih)
    }

    /// `-5 alpha_D / h^(D+2) (1 - q/2)^3` on four lanes, zero beyond the support through
    /// `t = max(1 - q/2, 0)`, as [`Kernel::gradient_factor_inv_branchless`].
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn gradient_factor_inv_avx2(
        &self,
        r: std::arch::x86_64::__m256d,
        ih: f64,
    ) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::*;
        if D == 1 {
            // SAFETY: the contract.
            return unsafe { default_gradient_factor_inv_avx2::<D, Self>(self, r, ih) };
        }
        // SAFETY: AVX2 is the contract.
        unsafe {
            // (0.5 r) ih as the scalar `0.5 * r * ih`
            let x = _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(0.5), r), _mm256_set1_pd(ih));
            let t = _mm256_max_pd(_mm256_sub_pd(_mm256_set1_pd(1.0), x), _mm256_setzero_pd());
            let ih2 = ih * ih;
            let a = _mm256_set1_pd(if D == 2 {
                -5.0 * 7.0 / (4.0 * PI) * ih2 * ih2
            } else {
                -5.0 * 21.0 / (16.0 * PI) * ih2 * ih2 * ih
            });
            _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(a, t), t), t)
        }
    }

    /// `-5 alpha_D / h^(D+2) (1 - q/2)^3` (eq 9's Wendland C2 gradient factor) on eight f32
    /// lanes, `t = max(1 - q/2, 0)`: zero beyond the support; the constant rounded once from
    /// f64.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn gradient_factor_inv_avx2_f32(
        &self,
        r: std::arch::x86_64::__m256,
        ih: f64,
    ) -> std::arch::x86_64::__m256 {
        use std::arch::x86_64::*;
        if D == 1 {
            let mut rs = [0.0f32; 8];
            // SAFETY: AVX2 is the contract.
            unsafe { _mm256_storeu_ps(rs.as_mut_ptr(), r) };
            let fw =
                rs.map(|r| <Self as Kernel<D>>::gradient_factor_inv(self, r as f64, ih) as f32);
            // SAFETY: as above.
            return unsafe { _mm256_loadu_ps(fw.as_ptr()) };
        }
        // SAFETY: AVX2 is the contract.
        unsafe {
            let x = _mm256_mul_ps(r, _mm256_set1_ps((0.5 * ih) as f32));
            let t = _mm256_max_ps(_mm256_sub_ps(_mm256_set1_ps(1.0), x), _mm256_setzero_ps());
            let ih2 = ih * ih;
            let a = _mm256_set1_ps(if D == 2 {
                (-5.0 * 7.0 / (4.0 * PI) * ih2 * ih2) as f32
            } else {
                (-5.0 * 21.0 / (16.0 * PI) * ih2 * ih2 * ih) as f32
            });
            _mm256_mul_ps(_mm256_mul_ps(_mm256_mul_ps(a, t), t), t)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrates W over a fine lattice (midpoint rule) and returns (sum W dV, sum grad W dV,
    /// sum r_x grad_x W dV) ; the last must be -1 (first moment of the gradient).
    fn moments<const D: usize, K: Kernel<D>>(k: K, h: f64) -> (f64, f64, f64) {
        let n = 200usize;
        let l = 2.0 * h;
        let dx = 2.0 * l / n as f64;
        let dv = dx.powi(D as i32);
        let mut idx = [0usize; D];
        let mut s0 = 0.0;
        let mut s1 = 0.0;
        let mut s2 = 0.0;
        loop {
            let mut x = SVector::<f64, D>::zeros();
            for k2 in 0..D {
                x[k2] = -l + (idx[k2] as f64 + 0.5) * dx;
            }
            let r = x.norm();
            s0 += k.value(r, h) * dv;
            let g = k.gradient(&x, h);
            s1 += g.sum() * dv;
            s2 += x[0] * g[0] * dv;
            let mut d = 0;
            loop {
                idx[d] += 1;
                if idx[d] < n {
                    break;
                }
                idx[d] = 0;
                d += 1;
                if d == D {
                    return (s0, s1, s2);
                }
            }
        }
    }

    #[test]
    fn kernels_are_normalised_in_2d_and_3d() {
        let h = 0.37;
        for (s0, s1, s2) in [
            moments::<2, _>(CubicSpline, h),
            moments::<2, _>(WendlandC2, h),
            moments::<3, _>(CubicSpline, h),
            moments::<3, _>(WendlandC2, h),
        ] {
            assert!((s0 - 1.0).abs() < 2e-4, "integral of W = {s0}");
            assert!(s1.abs() < 1e-9, "integral of grad W = {s1}");
            assert!((s2 + 1.0).abs() < 2e-3, "first moment of grad W = {s2}");
        }
    }

    #[test]
    fn gradient_is_antisymmetric_and_matches_finite_difference() {
        let h = 0.1;
        let r_ab = SVector::<f64, 3>::new(0.031, -0.07, 0.052);
        for kind in 0..2 {
            let (ga, gb, w, dwdr) = if kind == 0 {
                let k = CubicSpline;
                (
                    Kernel::<3>::gradient(&k, &r_ab, h),
                    Kernel::<3>::gradient(&k, &(-r_ab), h),
                    (|r: f64| Kernel::<3>::value(&CubicSpline, r, 0.1)) as fn(f64) -> f64,
                    Kernel::<3>::derivative(&k, r_ab.norm(), h),
                )
            } else {
                let k = WendlandC2;
                (
                    Kernel::<3>::gradient(&k, &r_ab, h),
                    Kernel::<3>::gradient(&k, &(-r_ab), h),
                    (|r: f64| Kernel::<3>::value(&WendlandC2, r, 0.1)) as fn(f64) -> f64,
                    Kernel::<3>::derivative(&k, r_ab.norm(), h),
                )
            };
            assert!((ga + gb).norm() <= 1e-15 * ga.norm());
            let r = r_ab.norm();
            let e = 1e-6;
            let fd = (w(r + e) - w(r - e)) / (2.0 * e);
            assert!((fd - dwdr).abs() < 1e-6 * dwdr.abs(), "fd {fd} vs {dwdr}");
        }
        // Compact support.
        assert_eq!(Kernel::<2>::value(&CubicSpline, 0.2, 0.1), 0.0);
        assert_eq!(Kernel::<2>::value(&WendlandC2, 0.2, 0.1), 0.0);
    }

    #[test]
    fn branchless_forms_match_the_branching_ones() {
        fn check<const D: usize, K: Kernel<D>>(k: K) {
            let ih = 1.0 / 0.2;
            for i in 0..=300 {
                let r = i as f64 * 0.2 * 2.5 / 300.0;
                let f = k.gradient_factor_inv(r, ih);
                let fb = k.gradient_factor_inv_branchless(r, ih);
                assert!(
                    (f - fb).abs() <= 1e-14 * f.abs(),
                    "D={D} r={r}: {f} vs {fb}"
                );
                let (w, f) = k.value_and_gradient_factor_inv(r, ih);
                let (wb, fb) = k.value_and_gradient_factor_inv_branchless(r, ih);
                assert!(
                    (w - wb).abs() <= 1e-14 * w.abs(),
                    "D={D} r={r}: {w} vs {wb}"
                );
                assert!(
                    (f - fb).abs() <= 1e-14 * f.abs(),
                    "D={D} r={r}: {f} vs {fb}"
                );
            }
        }
        check::<2, _>(CubicSpline);
        check::<3, _>(CubicSpline);
        check::<2, _>(WendlandC2);
        check::<3, _>(WendlandC2);
        check::<1, _>(WendlandC2);
    }

    #[test]
    fn joint_evaluation_matches_separate() {
        for q in [0.0, 0.3, 0.99, 1.0, 1.5, 1.999, 2.5] {
            let h = 0.2;
            let r = q * h;
            let (w, f) = Kernel::<2>::value_and_gradient_factor(&WendlandC2, r, h);
            assert!((w - Kernel::<2>::value(&WendlandC2, r, h)).abs() < 1e-12);
            assert!((f - Kernel::<2>::gradient_factor(&WendlandC2, r, h)).abs() < 1e-9);
            let (w, f) = Kernel::<3>::value_and_gradient_factor(&CubicSpline, r, h);
            assert!((w - Kernel::<3>::value(&CubicSpline, r, h)).abs() < 1e-12);
            assert!((f - Kernel::<3>::gradient_factor(&CubicSpline, r, h)).abs() < 1e-9);
        }
    }
    /// The AVX2 gradient factor of the vectorised pair loops is lane by lane bitwise the scalar
    /// branchless form, inside the support, at its edge, at r = 0 and beyond it (infinity: the
    /// masked tail lanes of the pair loops).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_gradient_factor_is_bitwise_the_scalar_form() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        fn check<const D: usize, K: Kernel<D>>(k: K) {
            use std::arch::x86_64::*;
            let h = 0.01 * 3f64.sqrt();
            let ih = 1.0 / h;
            let mut rs: Vec<f64> = (0..4001).map(|i| i as f64 * 2.2 * h / 4000.0).collect();
            rs.extend([2.0 * h, h, f64::INFINITY, 1e-300, 5e-3]);
            while !rs.len().is_multiple_of(4) {
                rs.push(0.0);
            }
            for r in rs.chunks(4) {
                let mut out = [0.0f64; 4];
                // SAFETY: AVX2 detected above; 4 f64 each.
                unsafe {
                    let v = k.gradient_factor_inv_avx2(_mm256_loadu_pd(r.as_ptr()), ih);
                    _mm256_storeu_pd(out.as_mut_ptr(), v);
                }
                for j in 0..4 {
                    let f = k.gradient_factor_inv_branchless(r[j], ih);
                    assert_eq!(
                        out[j].to_bits(),
                        f.to_bits(),
                        "D={D} r={}: {} vs {f}",
                        r[j],
                        out[j]
                    );
                }
            }
        }
        check::<2, _>(CubicSpline);
        check::<3, _>(CubicSpline);
        check::<1, _>(CubicSpline);
        check::<2, _>(WendlandC2);
        check::<3, _>(WendlandC2);
        check::<1, _>(WendlandC2);
    }
}
