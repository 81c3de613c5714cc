#include "autoshaper/identification/identify.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <fmt/format.h>
#include <limits>
#include <map>
#include <numbers>
#include <span>
#include <tuple>

namespace autoshaper::identification {

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
// A fitted component whose envelope falls by less than this over the window is persistent.
constexpr double kPersistentDecay = 0.05;

bool fail_with(std::string* error, std::string message) {
  if (error) *error = std::move(message);
  return false;
}

// 99.9 % quantile of χ²(dof), Wilson-Hilferty approximation (within 1 % for dof >= 3).
double chi2_quantile_999(double dof) {
  const double z = 3.0902;
  const double a = 2.0 / (9.0 * dof);
  const double c = 1.0 - a + z * std::sqrt(a);
  return dof * c * c * c;
}

double f_threshold(const ConfidenceOptions& c, std::size_t samples) {
  return c.f_per_log_samples * std::log(std::max(static_cast<double>(samples) / 2.0, 2.0));
}

double damped_hz(const DampedMode& m) {
  return m.natural_frequency_rad_s * std::sqrt(1.0 - m.damping_ratio * m.damping_ratio) / kTwoPi;
}

struct Band {
  double lo_hz;
  double hi_hz;
};

// What a fit needs to know about its data besides the samples.
struct Context {
  const IdentificationOptions* options;
  Band band;
  double quantization_step;  // 0 unknown
  ArNoise noise = {};        // the noise model the fit is whitened with (white: none)
  // The uniform runs (see uniform_runs) of the samples at runs_of, when known: residual_modes
  // on those very samples chooses among them without a grid pass of its own.
  std::span<const double> runs_of = {};
  std::span<const UniformRun> runs = {};
};

struct FitStats {
  double rss0 = 0.0;  // offset(+drift)-only model (whitened with coloured noise)
  std::vector<double> mode_energy;
  // Each mode's energy after the noise model's whitening filter: its share of the information
  // (what the significance test weighs against the innovation variance). = mode_energy when
  // the noise is white.
  std::vector<double> mode_information;
  std::vector<double> mode_amplitude;  // mean over windows
  double whiteness = 0.0;
  double whiteness_dof = 0.0;
  double imbalance = 0.0;  // max over windows
  double max_duration_s = 0.0;
  // Each window's residual, data minus model, before any whitening: the residual-mode and tail
  // searches, the noise model and the spike check look at it too (see residual_of).
  std::vector<std::vector<double>> residual;
};

FitStats fit_stats(std::span<const DecayView> views, const RefinerResult& fit, bool drift,
                   std::size_t lags, const ArNoise& noise, double quantization_step) {
  FitStats s;
  const std::size_t nm = fit.modes.size();
  s.mode_energy.assign(nm, 0.0);
  s.mode_information.assign(nm, 0.0);
  s.mode_amplitude.assign(nm, 0.0);
  std::vector<double> r;
  std::vector<std::vector<double>> u(noise.white() ? 0 : nm);
  for (std::size_t w = 0; w < views.size(); ++w) {
    const DecayView& v = views[w];
    double rss0 = 0.0;
    fit_coefficients(v, {}, drift, &rss0, &noise);
    s.rss0 += rss0;
    const WindowCoefficients& c = fit.windows[w];
    for (std::size_t m = 0; m < nm; ++m) s.mode_amplitude[m] += c.amplitude(m) / static_cast<double>(views.size());
    const std::size_t n = v.time_s.size();
    r.resize(n);
    for (auto& x : u) x.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double tau = v.time_s[i] - v.start_s;
      double model = c.offset + c.drift * tau;
      for (std::size_t m = 0; m < nm; ++m) {
        const double um = mode_component(fit.modes[m], c.cos_coeff[m], c.sin_coeff[m], tau);
        s.mode_energy[m] += um * um;
        if (!u.empty()) u[m][i] = um;
        model += um;
      }
      if (c.harmonic_mode < nm && (c.harmonic_cos != 0.0 || c.harmonic_sin != 0.0))
        model += harmonic_component(fit.modes[c.harmonic_mode], c, tau);
      r[i] = v.value[i] - model;
    }
    s.residual.push_back(r);
    if (!noise.white()) {
      // The checks below look at the innovations: what the noise model leaves unexplained.
      const std::vector<std::uint8_t> h = run_history(v.time_s);
      whiten(noise, h, r.data(), n);
      for (std::size_t m = 0; m < nm; ++m) {
        whiten(noise, h, u[m].data(), n);
        for (const double x : u[m]) s.mode_information[m] += x * x;
      }
    }
    // n samples cover n sample periods (a window of exactly two periods holds two cycles).
    const double period = n > 1 ? (v.time_s.back() - v.time_s.front()) / static_cast<double>(n - 1) : 0.0;
    s.max_duration_s = std::max(s.max_duration_s, v.time_s.back() - v.start_s + period);
    double r0 = 0.0;
    for (const double x : r) r0 += x * x;
    if (r0 > 0.0 && n > 2 * lags) {
      double q = 0.0;
      for (std::size_t k = 1; k <= lags; ++k) {
        double rk = 0.0;
        for (std::size_t i = k; i < n; ++i) rk += r[i] * r[i - k];
        q += (rk / r0) * (rk / r0);
      }
      s.whiteness += static_cast<double>(n) * q;
      // The AR coefficients were fitted to these residuals: their lags carry no test.
      s.whiteness_dof += static_cast<double>(lags) - static_cast<double>(std::min(noise.order(), lags - 1));
    }
    const std::size_t quarter = n / 4;
    if (quarter >= 8) {
      double first = 0.0;
      double last = 0.0;
      for (std::size_t i = 0; i < quarter; ++i) first += r[i] * r[i];
      for (std::size_t i = n - quarter; i < n; ++i) last += r[i] * r[i];
      // Rounding error is q²/12 where the signal sweeps through counts and less where it rests
      // on one: a decay that ends below a few counts has quieter residuals late for that alone.
      const double rounding = static_cast<double>(quarter) * quantization_step * quantization_step / 12.0;
      if (last + rounding > 0.0) s.imbalance = std::max(s.imbalance, std::sqrt(first / (last + rounding)));
    }
  }
  if (noise.white()) s.mode_information = s.mode_energy;
  return s;
}

struct Outcome {
  RefinerResult fit;
  FitStats stats;
  std::vector<ModeEstimate> modes;  // by contribution
  std::vector<DampedMode> fitted;   // same order as fit.modes
  std::optional<RejectionReason> reason;
  std::string detail;
  double f_statistic = 0.0;
  double f_thr = 0.0;
  bool quantization_limited = false;
  double widening = 1.0;
  // The fit failed only the residual-structure checks (whiteness, balance, noise floor):
  // everything about the modes themselves passed, the model may be wrong (see fit_chirped).
  bool model_mismatch = false;
  std::vector<std::size_t> mode_index;  // fit.modes index of each of `modes`
  std::vector<Disturbance> disturbances;  // fitted components that are not modes
  bool not_white = false;  // the mismatch was the whiteness check
  ArNoise noise;           // the noise model of the fit
};

// Window w's residual, data minus the fitted model: fit_stats' when it has looked at the fit
// (each pass over a window costs an exp and a sincos a sample and mode), else computed (the
// same sums in the same order: the same values).
std::vector<double> residual_of(const DecayView& v, const Outcome& out, std::size_t w) {
  if (w < out.stats.residual.size()) return out.stats.residual[w];
  std::vector<double> r(v.time_s.size());
  for (std::size_t i = 0; i < r.size(); ++i)
    r[i] = v.value[i] - decay_model(out.fit.modes, out.fit.windows[w], v.time_s[i] - v.start_s);
  return r;
}

// Frequency band of an amplitude-dependent mode (DampedMode::chirp_rad) over a window of
// duration_s: the instantaneous damped frequency ω_d + 2σβ e^{-2στ} at τ = 0 and at the end,
// with their standard deviations (first order, from the covariance of (ω_n, ζ, β)); and the
// design frequency, their geometric mean, with its (ω_n, ζ) covariance.
struct ChirpBand {
  double start_hz, end_hz, start_std_hz, end_std_hz;
  double centre_hz;             // damped
  Eigen::Matrix2d covariance;   // of (ω_n equivalent of the centre [rad/s], ζ)
};

ChirpBand chirp_band(const DampedMode& m, const Eigen::Matrix3d& c, double duration_s) {
  const double wn = m.natural_frequency_rad_s, z = m.damping_ratio, b = m.chirp_rad;
  const double bz = std::sqrt(1.0 - z * z);
  const double sigma = z * wn;
  const double e = std::exp(-2.0 * sigma * duration_s);
  const double wd = wn * bz;
  // d/d(ω_n, ζ, β) of ω_d + 2σβ e^{-2στ} (∂/∂σ = 2β e^{-2στ} (1 - 2στ)).
  auto gradient = [&](double tau) {
    const double ee = std::exp(-2.0 * sigma * tau);
    const double dsig = 2.0 * b * ee * (1.0 - 2.0 * sigma * tau);
    return Eigen::Vector3d(bz + z * dsig, -wn * z / bz + wn * dsig, 2.0 * sigma * ee);
  };
  const Eigen::Vector3d gs = gradient(0.0), ge = gradient(duration_s);
  const double ws = wd + 2.0 * sigma * b, we = wd + 2.0 * sigma * b * e;
  ChirpBand out{};
  out.start_hz = ws / kTwoPi;
  out.end_hz = we / kTwoPi;
  out.start_std_hz = std::sqrt(std::max(gs.dot(c * gs), 0.0)) / kTwoPi;
  out.end_std_hz = std::sqrt(std::max(ge.dot(c * ge), 0.0)) / kTwoPi;
  const double wc = std::sqrt(ws * we);
  out.centre_hz = wc / kTwoPi;
  // ω_c = √(ω_s ω_e): dω_c = ω_c/2 (dω_s/ω_s + dω_e/ω_e); as an undamped frequency ω_c / √(1-ζ²).
  const Eigen::Vector3d gc = 0.5 * wc * (gs / ws + ge / we) / bz;
  out.covariance(0, 0) = gc.dot(c * gc);
  out.covariance(0, 1) = out.covariance(1, 0) = gc.dot(c.col(1));
  out.covariance(1, 1) = c(1, 1);
  return out;
}

// The significance a servo tail (a transient component) needs, per coefficient: the AIC's 2
// for each of its k coefficients and its rate, far lower than a mode's 4 ln(N/2). A tail is
// never shaped: a spurious one costs a little σ (the covariance holds its parameters), while a
// missed one biases ζ the same way after every move, which no σ covers. With the BIC's ln N
// (15.2 for one 2 s window) the 3 µm tail of floor-vibration-50hz scored 12-14 in most windows
// (a 0.7 µm floor vibration on a 1 µm encoder: the rest no longer sits on one count and the
// residual's mean square doubles, 0.08 → 0.15-0.19 count²), was left out, and ζ came out 0.3 %
// low on every seed (the same −0.3 % as the clean baseline's with 1 µm white noise added).
double tail_threshold(std::size_t coefficients) {
  const double k = static_cast<double>(std::max<std::size_t>(coefficients, 1));
  return 2.0 * (k + 1.0) / k;
}

// The fit component (fit.modes index) holding the most energy.
std::size_t strongest_component(const Outcome& out) {
  std::size_t strongest = 0;
  for (std::size_t m = 0; m < out.fit.modes.size() && m < out.stats.mode_energy.size(); ++m)
    if (out.stats.mode_energy[m] > out.stats.mode_energy[strongest]) strongest = m;
  return strongest;
}

// One pass: refine, then drop modes that fail their own checks and refit, until every mode
// passes or none is left. Overall checks (F, whiteness, residual balance) follow.
// chirp: also fit the phase chirp β of init[0] (one window); that mode must pass its checks
// and its frequency band over the window must stay within confidence.max_band_ratio.
Outcome fit_and_gate(std::span<const DecayView> views, std::vector<DampedMode> init,
                     const Context& ctx, bool chirp = false) {
  const IdentificationOptions& opt = *ctx.options;
  const ConfidenceOptions& conf = opt.confidence;
  Outcome out;
  std::string dropped_detail;  // why a mode was dropped in an earlier pass
  std::optional<RejectionReason> dropped_reason;
  const std::size_t max_passes = init.size() + 1;
  for (std::size_t pass = 0; pass < max_passes; ++pass) {
    out = Outcome{};
    RefinerOptions refiner = opt.refiner;
    refiner.noise = ctx.noise;
    out.noise = ctx.noise;
    out.fit = refine_decays(views, init, refiner,
                            chirp ? std::optional<std::size_t>(0) : std::nullopt);
    if (!out.fit.converged) {
      out.reason = RejectionReason::low_confidence;
      out.detail = fmt::format("the refinement failed: {}", out.fit.message);
      return out;
    }
    out.stats = fit_stats(views, out.fit, opt.refiner.fit_drift, conf.whiteness_lags, ctx.noise,
                          ctx.quantization_step);
    const double sigma2 = out.fit.noise_variance;
    const std::size_t n = out.fit.num_samples;
    out.f_thr = f_threshold(conf, n);
    const double q = ctx.quantization_step;
    const double sigma = std::sqrt(sigma2);
    double max_amp = 0.0;
    for (const double a : out.stats.mode_amplitude) max_amp = std::max(max_amp, a);
    // Quantization dominates when the analog noise σ_a is below about 0.3 q (residual RMS
    // below √(0.09 + 1/12)·q) and the signal spans few counts: the rounding error is then
    // deterministic and biases ζ (by about 3 of the reported standard deviations at 8 counts),
    // which σ̂²(JᵀJ)⁻¹ does not know about. With σ_a ≥ q/2 the error is noise of variance
    // q²/12 and the covariance is honest.
    out.quantization_limited = q > 0.0 && sigma < 0.416 * q && max_amp < 100.0 * q;

    std::vector<std::size_t> keep;
    std::vector<std::size_t> failing;
    std::string first_failure;
    std::optional<RejectionReason> first_reason;
    const std::size_t strongest = strongest_component(out);
    for (std::size_t m = 0; m < out.fit.modes.size(); ++m) {
      const DampedMode& md = out.fit.modes[m];
      const double f = md.natural_frequency_rad_s / kTwoPi;
      const double zeta = md.damping_ratio;
      const double dof = 2.0 + 2.0 * static_cast<double>(views.size());
      const double f_mode = sigma2 > 0.0 ? out.stats.mode_information[m] / dof / sigma2 : 0.0;
      double widening = 1.0;
      if (out.quantization_limited && out.stats.mode_amplitude[m] > 0.0) {
        // Empirical (20 Hz, ζ = 0.03, σ_a = 0.02 q, 300 trials each): without widening the ζ
        // intervals covered 2 % of trials at 8 counts, 99.7 % at 20 and 96 % at 50 counts.
        const double counts = out.stats.mode_amplitude[m] / q;
        widening = std::clamp(1.0 + 2.0 * std::pow(8.0 / counts, 2), 1.0, 5.0);
      }
      const Eigen::Matrix2d cov = out.fit.covariance[m] * widening * widening;
      const double zeta_std = std::sqrt(std::max(cov(1, 1), 0.0));
      const double cycles = damped_hz(md) * out.stats.max_duration_s;
      // Components that are not vibration modes stay in the model and are reported apart: a
      // persistent vibration (it does not decay over the window: a floor, a fan, present at
      // rest too) and a non-oscillating transient (damped beyond the gate: a servo loop's tail
      // without feedforward). No shaper acts on either; left out of the model, they would
      // refuse the window.
      // A transient (a servo tail) is never shaped: it stays in the model at the BIC's
      // threshold (residual_transient), a mode needs the stricter one.
      const bool transient_kept = zeta >= conf.max_damping_ratio && f_mode >= tail_threshold(2 * views.size());
      if (!(chirp && m == 0) && (f_mode >= out.f_thr || transient_kept)) {
        // Persistent: its envelope hardly falls over the window, or its damping is not told
        // apart from zero (a lightly damped mode seen this briefly could not be shaped either).
        const double decay = zeta * md.natural_frequency_rad_s * out.stats.max_duration_s;
        const bool undamped = decay < kPersistentDecay ||
                              (out.fit.covariance_ok && zeta < 2.0 * zeta_std && zeta < 0.01);
        const bool persistent = undamped && f >= ctx.band.lo_hz && f <= ctx.band.hi_hz;
        const bool transient = zeta >= conf.max_damping_ratio;
        if (persistent || transient) {
          keep.push_back(m);
          out.disturbances.push_back(Disturbance{
              persistent ? ComponentKind::persistent : ComponentKind::transient, md,
              out.stats.mode_amplitude[m]});
          continue;
        }
      }
      std::string why;
      RejectionReason reason = RejectionReason::low_confidence;
      std::optional<ChirpBand> nonlinear;
      if (chirp && m == 0 && out.fit.covariance_ok)
        nonlinear = chirp_band(md, out.fit.chirp_covariance * widening * widening,
                               out.stats.max_duration_s);
      if (!(f_mode >= out.f_thr)) {
        why = fmt::format("mode at {:.3f} Hz does not stand out of the noise (F = {:.3g} < {:.3g})",
                          f, f_mode, out.f_thr);
        reason = RejectionReason::no_oscillation;
      } else if (!(zeta > 1e-5 && zeta < conf.max_damping_ratio)) {
        why = fmt::format("mode at {:.3f} Hz: damping ratio {:.4g} outside (0, {:.3g})", f, zeta,
                          conf.max_damping_ratio);
      } else if (f < ctx.band.lo_hz || f > ctx.band.hi_hz) {
        why = fmt::format("mode at {:.3f} Hz outside the band [{:.3g}, {:.3g}] Hz", f,
                          ctx.band.lo_hz, ctx.band.hi_hz);
      } else if (cycles < conf.min_cycles) {
        why = fmt::format("mode at {:.3f} Hz: only {:.2f} cycles observed (need {:.3g})", f,
                          cycles, conf.min_cycles);
      } else if (!out.fit.covariance_ok) {
        why = fmt::format("mode at {:.3f} Hz: covariance not computable (ill-conditioned fit)", f);
      } else if (!(zeta_std / zeta <= conf.max_relative_damping_std)) {
        why = fmt::format("mode at {:.3f} Hz: std(ζ)/ζ = {:.3g} above {:.3g}", f, zeta_std / zeta,
                          conf.max_relative_damping_std);
      } else if (nonlinear &&
                 !(std::max(nonlinear->start_hz, nonlinear->end_hz) <=
                       conf.max_band_ratio * std::min(nonlinear->start_hz, nonlinear->end_hz) &&
                   std::min(nonlinear->start_hz, nonlinear->end_hz) > 0.0)) {
        why = fmt::format("amplitude-dependent mode: its frequency goes from {:.3g} to {:.3g} Hz "
                          "over the window (ratio {:.3g} > {:.3g}): no single mode describes it",
                          nonlinear->start_hz, nonlinear->end_hz,
                          std::max(nonlinear->start_hz, nonlinear->end_hz) /
                              std::min(nonlinear->start_hz, nonlinear->end_hz),
                          conf.max_band_ratio);
      }
      if (why.empty()) {
        keep.push_back(m);
        ModeEstimate e;
        e.frequency_hz = f;
        e.damping_ratio = zeta;
        e.covariance = cov;
        e.frequency_std_hz = std::sqrt(std::max(cov(0, 0), 0.0)) / kTwoPi;
        e.damping_ratio_std = zeta_std;
        e.amplitude = out.stats.mode_amplitude[m];
        if (nonlinear) {
          // Design frequency: the middle of the band in log frequency, where a shaper whose
          // insensitivity is symmetric in ln ω covers both the large-amplitude start and the
          // small-amplitude end with the least width (reported as the undamped frequency
          // whose damped one it is, so that Mode::from_hz(f, ζ) lands on it).
          e.amplitude_dependent = true;
          e.chirp_rad = md.chirp_rad;
          e.chirp_std_rad = std::sqrt(std::max(out.fit.chirp_covariance(2, 2), 0.0)) * widening;
          e.small_amplitude_frequency_hz = f;
          e.small_amplitude_frequency_std_hz = e.frequency_std_hz;
          const bool rising = nonlinear->start_hz > nonlinear->end_hz;
          e.band_lo_hz = rising ? nonlinear->end_hz : nonlinear->start_hz;
          e.band_hi_hz = rising ? nonlinear->start_hz : nonlinear->end_hz;
          e.band_lo_std_hz = rising ? nonlinear->end_std_hz : nonlinear->start_std_hz;
          e.band_hi_std_hz = rising ? nonlinear->start_std_hz : nonlinear->end_std_hz;
          e.frequency_hz = nonlinear->centre_hz / std::sqrt(1.0 - zeta * zeta);
          e.covariance = nonlinear->covariance;
          e.frequency_std_hz = std::sqrt(std::max(e.covariance(0, 0), 0.0)) / kTwoPi;
        }
        out.modes.push_back(e);
        out.mode_index.push_back(m);
        out.widening = std::max(out.widening, widening);
      } else {
        failing.push_back(m);
        if (!first_reason || m == strongest) {
          first_failure = why;
          first_reason = reason;
        }
      }
    }
    if (failing.empty()) break;
    // Only the weakest failing component goes: a spurious neighbour (a split pencil pair, a
    // duplicate of a mode) must not take the real mode down with it in one pass.
    std::size_t weakest = failing.front();
    for (const std::size_t m : failing)
      if (out.stats.mode_energy[m] < out.stats.mode_energy[weakest]) weakest = m;
    const bool chirped_failed = chirp && std::find(failing.begin(), failing.end(), 0) != failing.end();
    for (const std::size_t m : failing)
      if (m != weakest) keep.push_back(m);
    std::sort(keep.begin(), keep.end());
    if (chirped_failed) {
      // The chirped mode itself failed: no amplitude-dependent estimate.
      out.modes.clear();
      out.reason = first_reason ? first_reason : RejectionReason::low_confidence;
      out.detail = first_failure;
      return out;
    }
    if (keep.empty()) {
      out.modes.clear();
      out.reason = first_reason;
      out.detail = first_failure;
      return out;
    }
    if (!dropped_reason) {
      dropped_reason = first_reason;
      dropped_detail = first_failure;
    }
    std::vector<DampedMode> next;
    for (const std::size_t m : keep) next.push_back(out.fit.modes[m]);
    init = std::move(next);
  }
  out.fitted = out.fit.modes;
  if (out.modes.empty()) {
    std::string what;
    for (const Disturbance& d : out.disturbances)
      what += fmt::format("{}{} at {:.3g} Hz (ζ {:.3g})", what.empty() ? "" : ", ", to_string(d.kind),
                          d.frequency_hz(), d.mode.damping_ratio);
    out.reason = dropped_reason.value_or(RejectionReason::no_oscillation);
    out.detail = dropped_reason ? fmt::format("{} (besides: {})", dropped_detail, what)
                                : fmt::format("no decaying vibration mode; only {}", what);
    return out;
  }

  // Overall checks.
  const double sigma2 = out.fit.noise_variance;
  const double p1 = static_cast<double>(out.fit.num_parameters) -
                    static_cast<double>(views.size()) * (opt.refiner.fit_drift ? 2.0 : 1.0);
  out.f_statistic = sigma2 > 0.0 ? (out.stats.rss0 - out.fit.rss) / p1 / sigma2 : 0.0;
  auto refuse = [&](RejectionReason reason, std::string detail) {
    out.modes.clear();
    out.reason = reason;
    out.detail = std::move(detail);
    return out;
  };
  if (!(out.f_statistic >= out.f_thr)) {
    return refuse(RejectionReason::no_oscillation,
                  fmt::format("no oscillation stands out of the noise (F = {:.3g} < {:.3g})",
                              out.f_statistic, out.f_thr));
  }
  // Residual structure (first failure reported): a fit refused only here has passed every
  // check of its modes; the model itself may be wrong (Outcome::model_mismatch).
  std::string mismatch;
  if (conf.check_whiteness && !out.quantization_limited && out.stats.whiteness_dof > 0.0) {
    const double limit = chi2_quantile_999(out.stats.whiteness_dof);
    if (out.stats.whiteness > limit) {
      mismatch = fmt::format("residuals are not white (portmanteau {:.4g} > {:.4g}): "
                             "unmodelled dynamics or coloured noise",
                             out.stats.whiteness, limit);
      out.not_white = true;
    }
  }
  // Rounding error vanishes where the signal rests on one count: no balance expected then.
  if (mismatch.empty() && !out.quantization_limited &&
      out.stats.imbalance > conf.max_residual_imbalance) {
    mismatch = fmt::format("residuals follow the vibration (RMS first/last quarter {:.3g} > "
                           "{:.3g}): wrong model",
                           out.stats.imbalance, conf.max_residual_imbalance);
  }
  if (mismatch.empty() && conf.noise_floor) {
    const double ratio = std::sqrt(sigma2) / *conf.noise_floor;
    if (ratio > conf.max_noise_floor_ratio) {
      mismatch = fmt::format("residual RMS is {:.3g}× the noise floor (limit {:.3g})", ratio,
                             conf.max_noise_floor_ratio);
    }
  }
  if (!mismatch.empty()) {
    out.model_mismatch = true;
    return refuse(RejectionReason::low_confidence, std::move(mismatch));
  }
  // Order by contribution to the residual vibration (of the modes; disturbances apart).
  auto energy = [&](std::size_t i) { return out.stats.mode_energy[out.mode_index[i]]; };
  double total = 0.0;
  for (std::size_t i = 0; i < out.modes.size(); ++i) total += energy(i);
  std::vector<std::size_t> order(out.modes.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    order[i] = i;
    out.modes[i].contribution = total > 0.0 ? energy(i) / total : 0.0;
  }
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return energy(a) > energy(b); });
  std::vector<ModeEstimate> sorted;
  for (const std::size_t i : order) sorted.push_back(out.modes[i]);
  out.modes = std::move(sorted);
  return out;
}

// A residual pencil mode this close to a fitted one (relative) is that mode's own misfit, not
// another mode. The fit of a close pair's stronger member alone leaves its neighbour in the
// residual only 2 % away (33.9 beside 33.2 Hz).
constexpr double kKnownModeWidth = 0.015;

// Modes in the residual of the fitted model that the first pencil missed (a weak mode hidden
// by a strong one): pencil on the residual's longest gap-free run.
std::vector<DampedMode> residual_modes(const DecayView& view, const Outcome& out,
                                       const Context& ctx) {
  std::vector<DampedMode> found;
  const std::vector<double> residual = residual_of(view, out, 0);
  const SegmentationOptions& seg = ctx.options->segmentation;
  const bool same_samples =
      view.time_s.data() == ctx.runs_of.data() && view.time_s.size() == ctx.runs_of.size();
  const UniformRun run =
      same_samples ? strongest_uniform_run(ctx.runs, residual, seg.min_samples)
                   : strongest_uniform_run(view.time_s, residual, seg.max_filled_gap, seg.min_samples);
  if (run.grid_length < 48) return found;
  const std::vector<double> r = uniform_run_values(view.time_s, residual, run);
  PencilOptions po = ctx.options->pencil;
  po.max_modes = ctx.options->max_modes;
  po.min_frequency_hz = ctx.band.lo_hz;
  po.max_frequency_hz = ctx.band.hi_hz;
  const PencilResult p = matrix_pencil(r, run.sample_period_s, po);
  const DecayView rv{view.start_s, view.time_s, residual};
  double rss_without = 0.0;
  fit_coefficients(rv, {}, ctx.options->refiner.fit_drift, &rss_without, &ctx.noise);
  for (const PencilMode& pm : p.modes) {
    // Relative distance to the nearest fitted mode.
    double nearest = std::numeric_limits<double>::infinity();
    for (const DampedMode& m : out.fit.modes)
      nearest = std::min(nearest, std::abs(m.natural_frequency_rad_s - pm.natural_frequency_rad_s) /
                                      pm.natural_frequency_rad_s);
    if (nearest < kKnownModeWidth) continue;
    // Worth a refit only if the candidate already explains enough of the residual to pass the
    // significance gate: at its pencil (ω, ζ), and within 5 % of a fitted mode at the ζ, of its
    // pencil's and a few times more, that explains most. Beside a strong mode the residual's
    // pencil gets ζ of a weak, quickly fading neighbour far too low (33.9 Hz ζ 0.09 beside
    // 33.2 Hz ζ 0.03: 0.012-0.021), at which it explains too little to be tried.
    const bool beside = nearest < 0.05;
    std::optional<DampedMode> best;
    double best_rss = rss_without;
    for (const double scale : {1.0, 2.0, 4.0, 8.0}) {
      if (scale > 1.0 && !beside) break;
      const DampedMode candidate{pm.natural_frequency_rad_s, std::min(pm.damping_ratio * scale, 0.5)};
      double rss_with = 0.0;
      fit_coefficients(rv, std::span(&candidate, 1), ctx.options->refiner.fit_drift, &rss_with, &ctx.noise);
      if (rss_with < best_rss) best_rss = rss_with, best = candidate;
    }
    const double f = (rss_without - best_rss) / 4.0 / out.fit.noise_variance;
    if (best && f >= out.f_thr) found.push_back(*best);
  }
  return found;
}

// A real pole of the servo loop (its tail after the move) too weak for the pencil's singular
// values but not for the whiteness test: a decaying exponential at the start of the residual.
// The rate is searched on a geometric grid (from a few per window to a third of the sample
// rate), with the residual's coefficients fitted at each; the best one enters the model as a
// heavily damped pair (as the pencil's transients do) when it explains enough of the residual
// to pass the significance gate. Without it the clean baseline's 35 Hz mode, whose decay
// starts with a 3 µm tail of real poles at 90/s and 315/s, had ζ 0.3 % low (10σ) in every
// window: an unmodelled tail is a bias, the same after every move, not noise.
std::optional<DampedMode> residual_transient(std::span<const DecayView> views, const Outcome& out) {
  constexpr double kTransientDamping = 0.99;
  if (views.empty() || out.fit.windows.size() < views.size()) return std::nullopt;
  // The residual of every window (the same machine has the same tail after every move; each
  // window keeps its own coefficient, as in the joint fit). It is orthogonal to the fitted
  // offset already, so one exponential column per window is regressed on it alone: for slow
  // rates that under-counts what the exponential explains (it is conservative), for fast ones
  // it is exact, and each rate costs only the samples where its exponential is not yet zero.
  std::vector<std::vector<double>> residual(views.size());
  std::vector<std::vector<double>> tau(views.size());
  double mean_square = 0.0, duration = 1e300, dt = 0.0;
  std::size_t samples = 0;
  for (std::size_t w = 0; w < views.size(); ++w) {
    const DecayView& v = views[w];
    if (v.time_s.size() < 48) return std::nullopt;
    residual[w] = residual_of(v, out, w);
    tau[w].resize(v.time_s.size());
    for (std::size_t i = 0; i < v.time_s.size(); ++i) {
      tau[w][i] = v.time_s[i] - v.start_s;
      mean_square += residual[w][i] * residual[w][i];
    }
    samples += v.time_s.size();
    duration = std::min(duration, v.time_s.back() - v.start_s);
    dt = std::max(dt, median_sample_period(v.time_s));
  }
  // The residual's own mean square, not the fit's innovation variance: with coloured noise the
  // unwhitened residual is what is regressed here (the refit's gate then weighs the tail on
  // whitened data).
  mean_square /= static_cast<double>(samples);
  if (!(duration > 0.0 && dt > 0.0 && mean_square > 0.0)) return std::nullopt;
  double best_gain = 0.0, best_rate = 0.0;
  for (double rate = 4.0 / duration; rate <= 0.34 / dt; rate *= 1.12) {
    const bool known = std::any_of(out.fit.modes.begin(), out.fit.modes.end(), [&](const DampedMode& m) {
      return m.damping_ratio > 0.9 && std::abs(std::log(m.damping_ratio * m.natural_frequency_rad_s / rate)) < 0.3;
    });
    if (known) continue;
    const double horizon = 20.0 / rate;  // e^{-20}: nothing left
    const double step = std::exp(-rate * dt);
    double gain = 0.0;
    for (std::size_t w = 0; w < views.size(); ++w) {
      double re = 0.0, ee = 0.0, e = 1.0;
      for (std::size_t i = 0; i < tau[w].size() && tau[w][i] < horizon; ++i) {
        // On the sample grid by recurrence; across a gap or jitter exactly.
        const double gap = i > 0 ? tau[w][i] - tau[w][i - 1] : -1.0;
        e = std::abs(gap - dt) < 1e-6 * dt ? e * step : std::exp(-rate * tau[w][i]);
        re += residual[w][i] * e;
        ee += e * e;
      }
      if (ee > 0.0) gain += re * re / ee;
    }
    if (gain > best_gain) best_gain = gain, best_rate = rate;
  }
  // On pure white noise the best of the ~40 rates often passes this low threshold; a false one
  // is dropped again by the refit's gate (which weighs the heavily damped pair on whitened
  // data) or stays as a few parameters more, which widen σ but do not bias the modes.
  const double f = best_gain / static_cast<double>(views.size()) / mean_square;
  if (!(best_rate > 0.0 && f >= tail_threshold(views.size()))) return std::nullopt;
  return DampedMode{best_rate / kTransientDamping, kTransientDamping};
}

Outcome fit_with_search(std::span<const DecayView> views, std::vector<DampedMode> init,
                        const Context& ctx) {
  Outcome out = fit_and_gate(views, init, ctx);
  const auto max_modes = static_cast<std::size_t>(ctx.options->max_modes);
  if (out.fit.converged && !out.fit.modes.empty() && out.fit.modes.size() < max_modes) {
    std::vector<DampedMode> extra = residual_modes(views[0], out, ctx);
    if (!extra.empty()) {
      std::vector<DampedMode> more = out.fit.modes;
      for (const DampedMode& m : extra)
        if (more.size() < max_modes) more.push_back(m);
      Outcome bigger = fit_and_gate(views, more, ctx);
      // Also when both fail only their whiteness check and the bigger one, every component of
      // it passing its own gates, is whiter: a weak mode beside a servo tail (the remnant of a
      // shaped mode, 2-3 counts beside a 400-count tail in the realistic demo) leaves the
      // residuals coloured, and left out here the refit with coloured noise starts without
      // it, and its AR model absorbs the mode's line instead.
      const bool whiter = out.not_white && bigger.not_white && bigger.model_mismatch &&
                          bigger.fit.modes.size() == more.size() &&
                          bigger.stats.whiteness < out.stats.whiteness;
      if (bigger.fit.converged && (bigger.modes.size() > out.modes.size() ||
                                   (out.modes.empty() && !bigger.modes.empty()) || whiter)) {
        out = std::move(bigger);
      }
    }
  }
  // A servo tail at the start of a fit that passed, or failed only its whiteness check (every
  // mode passed its own gates): at most two, beside max_modes (they are not modes). Kept when
  // the refit passes, or, after a whiteness failure, is at least whiter. Also when the fit
  // passed: with coloured noise or a persistent vibration in the model the tail no longer
  // fails the whiteness test, but it still biases ζ (AR(1) φ 0.6: −0.5 % in 4 of 5 seeds).
  for (int extra = 0; extra < 2 && (out.not_white || !out.reason) && out.fit.converged &&
                      !out.fit.modes.empty();
       ++extra) {
    const std::optional<DampedMode> tail = residual_transient(views, out);
    if (!tail) break;
    std::vector<DampedMode> more = out.fit.modes;
    more.push_back(*tail);
    Outcome bigger = fit_and_gate(views, more, ctx);
    if (!bigger.fit.converged || bigger.modes.size() < out.modes.size()) break;
    if (bigger.reason && !(out.reason && bigger.not_white && bigger.stats.whiteness < out.stats.whiteness))
      break;
    // A tail does not oscillate (ζ ≥ 0.95: under a third of a radian over its life) and only
    // corrects the modes: one that the refit turned into a damped oscillation, or that moved a
    // mode by more than 1 %, explains something else (the start of an amplitude-dependent
    // mode, which its own refit should see). Components keep their order unless one is dropped.
    const std::vector<DampedMode>& was = out.fit.modes;
    const std::vector<DampedMode>& now = bigger.fit.modes;
    bool tail_only = now.size() == more.size() && now.back().damping_ratio >= 0.95;
    for (std::size_t m = 0; tail_only && m < was.size(); ++m)
      tail_only = std::abs(std::log(now[m].natural_frequency_rad_s / was[m].natural_frequency_rad_s)) < 0.01;
    if (!tail_only) break;
    out = std::move(bigger);
  }
  return out;
}

// The noise model of a fit's residuals (pooled over its windows, runs broken at gaps).
ArNoise residual_noise(std::span<const DecayView> views, const Outcome& out,
                       std::size_t max_order) {
  std::vector<std::vector<double>> r(views.size());
  std::vector<std::vector<std::uint8_t>> h(views.size());
  std::vector<std::span<const double>> rs;
  std::vector<std::span<const std::uint8_t>> hs;
  for (std::size_t w = 0; w < views.size() && w < out.fit.windows.size(); ++w) {
    const DecayView& v = views[w];
    r[w] = residual_of(v, out, w);
    h[w] = run_history(v.time_s);
    rs.emplace_back(r[w]);
    hs.emplace_back(h[w]);
  }
  return estimate_ar_noise(rs, hs, max_order);
}

// White noise first. When the fit fails only its whiteness check, the noise may be coloured:
// an AR(p) model of the residuals (order by BIC) whitens a second fit (generalized least
// squares), whose every gate then looks at the innovations. A missing mode is not hidden by
// it: the residual balance, the residual-mode search and the F tests still apply.
Outcome fit_with_noise(std::span<const DecayView> views, const std::vector<DampedMode>& init,
                       const Context& ctx) {
  Outcome out = fit_with_search(views, init, ctx);
  const IdentificationOptions& opt = *ctx.options;
  if (!(out.reason && out.not_white && opt.max_noise_order > 0 && out.fit.converged &&
        !out.fit.modes.empty()))
    return out;
  ArNoise noise = residual_noise(views, out, opt.max_noise_order);
  if (noise.white()) return out;
  Context coloured = ctx;
  coloured.noise = std::move(noise);
  Outcome c = fit_with_search(views, out.fit.modes, coloured);
  // Also when it fails only the residual checks: the amplitude-dependent refit goes on from it.
  if (!c.reason || (c.model_mismatch && !c.not_white)) return c;
  out.detail += fmt::format("; refitted with AR({}) noise: {}", c.noise.order(), c.detail);
  return out;
}

// The weaker member (its fit.modes index) of two modes a few per cent apart whose weaker one is
// damped more than twice as fast, the strongest component being the other: the pair may be one
// mode of a hardening or softening coupling, whose ring at large amplitude the linear model
// takes for a second, quickly fading mode (hardening-2pct: 33.21 Hz ζ 0.031 and 33.95 Hz
// ζ 0.091 on every seed).
std::optional<std::size_t> fading_partner(const Outcome& out) {
  const std::vector<DampedMode>& m = out.fit.modes;
  if (m.size() < 2 || out.stats.mode_energy.size() < m.size()) return std::nullopt;
  const std::size_t strongest = strongest_component(out);
  const DampedMode& a = m[strongest];
  for (std::size_t k = 0; k < m.size(); ++k) {
    if (k == strongest || m[k].damping_ratio >= 0.9) continue;  // a servo tail is not a partner
    if (std::abs(std::log(m[k].natural_frequency_rad_s / a.natural_frequency_rad_s)) < 0.05 &&
        m[k].damping_ratio > 2.0 * a.damping_ratio)
      return k;
  }
  return std::nullopt;
}

// A window whose linear fit failed only the residual-structure checks: refit its strongest mode
// with the phase chirp β (an amplitude-dependent frequency, DampedMode::chirp_rad), the
// envelope's correction γ and the third harmonic such a restoring force adds. Confident only if
// the refit passes every gate and the extra terms are significant: their F statistic,
// (RSS_linear - RSS_chirp) / 4 / σ̂², above the same threshold as a mode's.
Outcome fit_chirped(const DecayView& view, const Outcome& linear, const Context& base,
                    std::optional<std::size_t> instead_of = std::nullopt) {
  Context ctx = base;
  ctx.noise = linear.noise;  // the noise model the linear fit ended with
  // The chirped mode first (swapped with the first), without the one it replaces.
  const std::size_t strongest = strongest_component(linear);
  std::vector<DampedMode> init = linear.fit.modes;
  std::swap(init[0], init[strongest]);
  if (instead_of) init.erase(init.begin() + static_cast<std::ptrdiff_t>(*instead_of == 0 ? strongest : *instead_of));
  Outcome out = fit_and_gate(std::span<const DecayView>(&view, 1), init, ctx, true);
  if (out.reason || !out.fit.converged) return out;
  if (instead_of) {
    // In place of a mode: as many parameters (its ω, ζ and two coefficients against β, γ and
    // the harmonic's two), so the better fit is the smaller residual; within Δχ² = 2 of each
    // other the data cannot tell them apart (a chirp at 5 Hz, β = -0.75: 3 of 20 trials), and
    // the one mode with its band is the shorter shaper for the same plants.
    if (!(out.fit.rss < linear.fit.rss + 2.0 * out.fit.noise_variance)) {
      out.modes.clear();
      out.reason = RejectionReason::low_confidence;
      out.detail = "the amplitude-dependent mode fits no better than the pair";
    }
    return out;
  }
  // Four extra parameters: β, γ and the third harmonic's two coefficients.
  const double f_chirp = out.fit.noise_variance > 0.0
                             ? (linear.fit.rss - out.fit.rss) / 4.0 / out.fit.noise_variance
                             : 0.0;
  if (!(f_chirp >= out.f_thr)) {
    out.modes.clear();
    out.reason = RejectionReason::low_confidence;
    out.detail = fmt::format("the amplitude-dependent term is not significant (F = {:.3g} < {:.3g})",
                             f_chirp, out.f_thr);
  }
  return out;
}

Band band_for(const IdentificationOptions& o, double sample_period_s) {
  const double nyquist_hi = sample_period_s > 0.0 ? 0.45 / sample_period_s : 1e9;
  const double hi = o.max_frequency_hz > 0.0 ? std::min(o.max_frequency_hz, nyquist_hi) : nyquist_hi;
  return Band{o.min_frequency_hz, hi};
}

double quantization_for(const IdentificationOptions& o, std::span<const double> values) {
  if (o.counts_per_unit) return 1.0 / *o.counts_per_unit;
  return detect_quantization_step(values).value_or(0.0);
}

DecayView view_of(const FreeDecay& d) { return DecayView{d.start_s, d.time_s, d.value}; }

// Spikes: samples that stand off the fitted decay alone. The residual's second difference
// d_i = r_i - (r_{i-1} + r_{i+1}) / 2 cancels what the model leaves smooth (an unmodelled
// mode, a slowly changing frequency) and keeps a single-sample spike whole; its scale is
// robust (1.4826 × MAD), so a few spikes do not hide themselves. A spike is a local maximum of
// |d| above kOutlierSigmas of that scale (and above one quantization step).
std::optional<RejectedWindow> check_outliers(const FreeDecay& decay, const Outcome& out,
                                             double quantization_step) {
  constexpr double kOutlierSigmas = 6.0;
  if (out.fit.modes.empty() || out.fit.windows.empty()) return std::nullopt;
  const std::size_t n = decay.size();
  if (n < 16) return std::nullopt;
  const std::vector<double> r = residual_of(view_of(decay), out, 0);
  std::vector<double> d(n, 0.0);
  for (std::size_t i = 1; i + 1 < n; ++i) d[i] = r[i] - 0.5 * (r[i - 1] + r[i + 1]);
  std::vector<double> a(d.begin() + 1, d.end() - 1);
  for (double& x : a) x = std::abs(x);
  auto mid = a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2);
  std::nth_element(a.begin(), mid, a.end());
  const double scale = std::max(1.4826 * *mid, quantization_step / std::sqrt(12.0));
  const double limit = std::max(kOutlierSigmas * scale, quantization_step);
  if (!(limit > 0.0)) return std::nullopt;
  std::size_t count = 0;
  double worst = 0.0, worst_t = 0.0;
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const double x = std::abs(d[i]);
    if (x > limit && x >= std::abs(d[i - 1]) && x >= std::abs(d[i + 1])) {
      ++count;
      if (x > worst) {
        worst = x;
        worst_t = decay.time_s[i];
      }
    }
  }
  if (count == 0) return std::nullopt;
  return RejectedWindow{
      decay.start_s, RejectionReason::outlier,
      fmt::format("{} sample(s) stand off the fitted decay by more than {:.0f} × the robust noise "
                  "scale {:.3g} (worst {:.4g} at t = {:.4f} s): spikes in the measurement",
                  count, kOutlierSigmas, scale, worst, worst_t)};
}

}  // namespace

bool ConfidenceOptions::is_valid(std::string* error) const {
  if (!(f_per_log_samples > 0.0))
    return fail_with(error, fmt::format("confidence.f_per_log_samples must be > 0, got {}",
                                        f_per_log_samples));
  if (!(max_relative_damping_std > 0.0))
    return fail_with(error, "confidence.max_relative_damping_std must be > 0");
  if (!(max_damping_ratio > 0.0 && max_damping_ratio < 1.0))
    return fail_with(error, fmt::format("confidence.max_damping_ratio must be in (0, 1), got {}",
                                        max_damping_ratio));
  if (!(min_cycles >= 0.0)) return fail_with(error, "confidence.min_cycles must be >= 0");
  if (whiteness_lags < 1) return fail_with(error, "confidence.whiteness_lags must be >= 1");
  if (!(max_residual_imbalance > 1.0))
    return fail_with(error, "confidence.max_residual_imbalance must be > 1");
  if (noise_floor && !(*noise_floor > 0.0))
    return fail_with(error, "confidence.noise_floor must be > 0 when given");
  if (!(max_noise_floor_ratio >= 1.0))
    return fail_with(error, "confidence.max_noise_floor_ratio must be >= 1");
  if (!(agreement_frequency_tolerance >= 0.0) || !(agreement_damping_tolerance >= 0.0))
    return fail_with(error, "confidence agreement tolerances must be >= 0");
  if (!(max_band_ratio >= 1.0))
    return fail_with(error, fmt::format("confidence.max_band_ratio must be >= 1, got {}",
                                        max_band_ratio));
  return true;
}

bool IdentificationOptions::is_valid(std::string* error) const {
  if (max_modes < 1 || max_modes > 8)
    return fail_with(error, fmt::format("max_modes must be in 1..8, got {}", max_modes));
  if (!(min_frequency_hz >= 0.0) || !(max_frequency_hz >= 0.0) ||
      (max_frequency_hz > 0.0 && max_frequency_hz <= min_frequency_hz))
    return fail_with(error, fmt::format("band [{}, {}] Hz is not valid (max 0 means automatic)",
                                        min_frequency_hz, max_frequency_hz));
  if (counts_per_unit && !(*counts_per_unit > 0.0 && std::isfinite(*counts_per_unit)))
    return fail_with(error, fmt::format("counts_per_unit must be finite and > 0, got {}",
                                        *counts_per_unit));
  if (max_windows_in_fit < 1) return fail_with(error, "max_windows_in_fit must be >= 1");
  if (max_noise_order > 8)
    return fail_with(error, fmt::format("max_noise_order must be in 0..8, got {}", max_noise_order));
  PencilOptions p = pencil;
  p.max_modes = max_modes;
  p.min_frequency_hz = 0.0;
  p.max_frequency_hz = 0.0;
  return segmentation.is_valid(error) && p.is_valid(error) && refiner.is_valid(error) &&
         confidence.is_valid(error);
}

double FittedWindow::model(double time_s) const {
  return decay.rest_position + decay_model(modes, coefficients, time_s - decay.start_s);
}

namespace {

// A linear mode has one frequency and one damping ratio at every amplitude; friction, backlash
// or a hardening coupling give the ring at large amplitude another than at small, which the
// linear fit averages with a σ that knows nothing of it (everything-together's servo axes,
// Coulomb friction 15 N: frequency 0.02-0.1 % off on every seed, z up to 10; without the
// friction within ±4). So the decay's large-amplitude part, until the dominant mode's envelope
// has fallen to a third (at most the first half of the window), is fitted again; where it
// differs from the whole by more than 3σ of their difference, half the difference between the
// two parts is the spread the nonlinearity puts on the estimate: each mode's amplitude_spread,
// added to its σ in quadrature (here, and to the combined estimate's without the 1/√N of
// repeated windows: it is a bias, not noise). One more fit a window, of its short loud part
// (a sixth of a 2 s window at 20 Hz, ζ 0.03).
// σ of the frequency and of ζ scaled by rf and rz (the covariance with them).
void scale_sigma(ModeEstimate& m, double rf, double rz) {
  m.frequency_std_hz *= rf;
  m.damping_ratio_std *= rz;
  m.covariance(0, 0) *= rf * rf;
  m.covariance(1, 1) *= rz * rz;
  m.covariance(0, 1) *= rf * rz;
  m.covariance(1, 0) *= rf * rz;
}

// After the chirp took the place of a fading partner k of `pair` (see fading_partner): the band
// of the amplitude-dependent mode also holds the partner's frequency (where the pair is one
// mode it is where the ring starts; where it is a real neighbour the shaper must cover it: the
// chirp's own band stopped short of it, 33.5 against 33.76 Hz). And the two models tell the
// backbone and ζ apart by more than their σ (hardening-2pct: ζ 0.0316 ± 0.0001 against the
// pair's 0.0310; the simulator's coupling is not the chirp's law exactly): half the difference
// from the pair's stronger mode is the models' spread, kept as amplitude_spread and added to σ
// in quadrature, here and again, not reduced, over the windows.
void absorb_partner(std::vector<ModeEstimate>& chirped, const Outcome& pair, std::size_t k) {
  const DampedMode& a = pair.fit.modes[strongest_component(pair)];
  const DampedMode& b = pair.fit.modes[k];
  const double bz = std::sqrt(1.0 - b.damping_ratio * b.damping_ratio);
  const double b_damped = b.natural_frequency_rad_s * bz / kTwoPi;
  const double b_damped_std =
      k < pair.fit.covariance.size() ? std::sqrt(std::max(pair.fit.covariance[k](0, 0), 0.0)) * bz / kTwoPi : 0.0;
  for (ModeEstimate& m : chirped) {
    if (!m.amplitude_dependent) continue;
    if (b_damped > m.band_hi_hz) m.band_hi_hz = b_damped, m.band_hi_std_hz = std::max(m.band_hi_std_hz, b_damped_std);
    if (b_damped < m.band_lo_hz) m.band_lo_hz = b_damped, m.band_lo_std_hz = std::max(m.band_lo_std_hz, b_damped_std);
    m.frequency_hz = std::sqrt(m.band_lo_hz * m.band_hi_hz) / std::sqrt(1.0 - m.damping_ratio * m.damping_ratio);
    m.amplitude_spread_hz = 0.5 * std::abs(m.small_amplitude_frequency_hz - a.natural_frequency_rad_s / kTwoPi);
    m.amplitude_spread_damping = 0.5 * std::abs(m.damping_ratio - a.damping_ratio);
    m.small_amplitude_frequency_std_hz = std::hypot(m.small_amplitude_frequency_std_hz, m.amplitude_spread_hz);
    const double rz = std::hypot(m.damping_ratio_std, m.amplitude_spread_damping) / m.damping_ratio_std;
    scale_sigma(m, 1.0, rz);
  }
}

// The number of samples of a decay's loud part: until the envelope of the dominant mode (ω_n,
// ζ) has fallen to a third, at most half the window; 0 when either part would be shorter than
// three cycles or the segmenter's minimum length.
std::size_t loud_part(const FreeDecay& decay, const DampedMode& dominant, std::size_t min_samples) {
  if (decay.time_s.size() < 2) return 0;
  const double sigma = dominant.natural_frequency_rad_s * dominant.damping_ratio;
  const double duration = decay.time_s.back() - decay.start_s;
  const double split_tau = std::min(0.5 * duration, sigma > 0.0 ? std::log(3.0) / sigma : duration);
  const double cycle = kTwoPi / dominant.natural_frequency_rad_s;
  const auto split = static_cast<std::size_t>(
      std::lower_bound(decay.time_s.begin(), decay.time_s.end(), decay.start_s + split_tau) -
      decay.time_s.begin());
  if (split_tau < 3.0 * cycle || duration - split_tau < 3.0 * cycle || split < min_samples ||
      decay.time_s.size() - split < min_samples)
    return 0;
  return split;
}

void amplitude_spread(const FreeDecay& decay, const Outcome& out, const Context& base,
                      std::vector<ModeEstimate>& modes) {
  if (modes.empty()) return;
  std::size_t dominant = 0;
  for (std::size_t m = 0; m < modes.size(); ++m) {
    if (modes[m].amplitude_dependent) return;
    if (modes[m].amplitude > modes[dominant].amplitude) dominant = m;
  }
  const ModeEstimate& d = modes[dominant];
  const std::size_t split = loud_part(decay, {kTwoPi * d.frequency_hz, d.damping_ratio},
                                      base.options->segmentation.min_samples);
  if (split == 0) return;
  RefinerOptions refiner = base.options->refiner;
  refiner.noise = out.noise;
  const std::span<const double> t(decay.time_s), v(decay.value);
  const DecayView head{decay.start_s, t.first(split), v.first(split)};
  const RefinerResult large = refine_decays(std::span<const DecayView>(&head, 1), out.fit.modes, refiner);
  if (!large.converged || !large.covariance_ok) return;
  for (std::size_t i = 0; i < modes.size() && i < out.mode_index.size(); ++i) {
    ModeEstimate& m = modes[i];
    // The loud part's refit starts from the whole's components in their order: the same
    // component, where it stayed a mode near the same frequency (not another component that
    // wandered there: clean-baseline seed 5, a servo tail turned into a 33 Hz ζ 0.88 "mode").
    const std::size_t k = out.mode_index[i];
    if (k >= large.modes.size()) continue;
    const double f = large.modes[k].natural_frequency_rad_s / kTwoPi;
    if (!(std::abs(std::log(f / m.frequency_hz)) < 0.05 && large.modes[k].damping_ratio < 0.9)) continue;
    std::optional<ModeEstimate> b = ModeEstimate{};
    b->frequency_hz = f;
    b->damping_ratio = large.modes[k].damping_ratio;
    b->frequency_std_hz = std::sqrt(std::max(large.covariance[k](0, 0), 0.0)) / kTwoPi;
    b->damping_ratio_std = std::sqrt(std::max(large.covariance[k](1, 1), 0.0));
    // The whole decay's estimate is the efficient mean of its two parts' (weights 1/σ²), so
    // with the large-amplitude part's b: Var(whole − b) = σ_b² − σ², and the small-amplitude
    // part's estimate lies (whole − b) / (1 − σ²/σ_b²) from b; half that is the spread.
    // Only where the small-amplitude part holds at least a quarter of the information
    // (σ²/σ_b² <= 3/4): with less its estimate is too loose to set a spread by, and the
    // extrapolation blows up (clean-baseline seed 5: σ_b of ζ equal to the whole's to 1e-8
    // relative, and σ_ζ widened ×12000).
    // The signed spread and its σ (split), and the spread where the window alone tells it.
    struct Split {
      double value = 0.0, std = 0.0;
    };
    auto split_of = [](double x, double sx, double y, double sy) {
      const double var = sy * sy - sx * sx;
      if (!(sy > 0.0 && var >= 0.25 * sy * sy)) return Split{};
      const double r = var / (sy * sy);
      return Split{0.5 * (x - y) / r, 0.5 * std::sqrt(var) / r};
    };
    auto spread = [](Split s) { return s.std > 0.0 && std::abs(s.value) > 3.0 * s.std ? std::abs(s.value) : 0.0; };
    const Split sf = split_of(m.frequency_hz, m.frequency_std_hz, b->frequency_hz, b->frequency_std_hz);
    const Split sz = split_of(m.damping_ratio, m.damping_ratio_std, b->damping_ratio, b->damping_ratio_std);
    m.amplitude_split_hz = sf.value, m.amplitude_split_hz_std = sf.std;
    m.amplitude_split_damping = sz.value, m.amplitude_split_damping_std = sz.std;
    m.amplitude_spread_hz = spread(sf);
    m.amplitude_spread_damping = spread(sz);
    if (m.amplitude_spread_hz == 0.0 && m.amplitude_spread_damping == 0.0) continue;
    const double rf = std::hypot(m.frequency_std_hz, m.amplitude_spread_hz) / m.frequency_std_hz;
    const double rz = std::hypot(m.damping_ratio_std, m.amplitude_spread_damping) / m.damping_ratio_std;
    scale_sigma(m, rf, rz);
  }
}

}  // namespace

DecayEstimate estimate_decay(const FreeDecay& whole, const IdentificationOptions& options) {
  assert(options.is_valid(nullptr));
  DecayEstimate est;
  est.start_s = whole.start_s;
  est.fit.decay = whole;
  est.quantization_step = quantization_for(options, whole.value);
  // One grid pass over the samples for the content checks, the initializer's run and the
  // residual-mode search.
  std::vector<UniformRun> runs;
  if (auto rejected = check_free_decay(whole, options.segmentation, est.quantization_step, &runs)) {
    est.rejection = std::move(rejected);
    return est;
  }
  const UniformRun run = strongest_uniform_run(runs, whole.value, options.segmentation.min_samples);
  const Band band = band_for(options, run.sample_period_s);
  PencilOptions po = options.pencil;
  po.max_modes = options.max_modes;
  po.min_frequency_hz = band.lo_hz;
  po.max_frequency_hz = band.hi_hz;
  const std::vector<double> uniform = uniform_run_values(whole.time_s, whole.value, run);
  PencilResult pencil = matrix_pencil(uniform, run.sample_period_s, po);
  // A strongly damped mode fills only the start of a long window: the noise of the rest hides
  // it from the singular values. Look again at the first half, quarter, eighth (the run starts
  // at the move end when there is no long gap there).
  for (std::size_t len = uniform.size() / 2; pencil.modes.empty() && len >= 96; len /= 2) {
    pencil = matrix_pencil(std::span<const double>(uniform).first(len), run.sample_period_s, po);
  }
  est.noise_std = pencil.noise_std;
  if (pencil.modes.empty()) {
    est.rejection = RejectedWindow{
        whole.start_s, RejectionReason::no_oscillation,
        fmt::format("no damped oscillation in [{:.3g}, {:.3g}] Hz above the noise (model order "
                    "{} from the singular values)",
                    band.lo_hz, band.hi_hz, pencil.model_order)};
    return est;
  }
  // Across a gap longer than a quarter period of the fastest mode found (and longer than the
  // gaps the run bridges) the number of cycles is open, and a fit through it can slip one: only the stretch without such a gap that holds
  // the initializer's run is fitted. The plugin's soak test: 13 samples after the move end,
  // 0.53 s lost while the worker fell behind, then the rest; fitted whole, 12.54 ± 0.05 Hz
  // from an 11 Hz mode.
  double fastest_hz = 0.0;
  for (const PencilMode& m : pencil.modes) fastest_hz = std::max(fastest_hz, m.natural_frequency_rad_s / kTwoPi);
  FreeDecay cut;
  if (fastest_hz > 0.0 && !whole.time_s.empty()) {
    // Never shorter than the gaps the initializer's run bridges itself (max_filled_gap frames).
    const double max_gap =
        std::max(0.25 / fastest_hz,
                 (static_cast<double>(options.segmentation.max_filled_gap) + 1.5) * run.sample_period_s);
    std::size_t lo = run.first, hi = std::min(run.first + std::max<std::size_t>(run.count, 1), whole.size());
    while (lo > 0 && whole.time_s[lo] - whole.time_s[lo - 1] <= max_gap) --lo;
    while (hi < whole.size() && whole.time_s[hi] - whole.time_s[hi - 1] <= max_gap) ++hi;
    if (lo > 0 || hi < whole.size()) {
      cut.start_s = whole.start_s;
      cut.end_s = whole.end_s;
      cut.rest_position = whole.rest_position;
      cut.time_s.assign(whole.time_s.begin() + static_cast<std::ptrdiff_t>(lo),
                        whole.time_s.begin() + static_cast<std::ptrdiff_t>(hi));
      cut.value.assign(whole.value.begin() + static_cast<std::ptrdiff_t>(lo),
                       whole.value.begin() + static_cast<std::ptrdiff_t>(hi));
      est.fit.decay = cut;
    }
  }
  const FreeDecay& decay = cut.time_s.empty() ? whole : cut;
  std::vector<DampedMode> init;
  for (const PencilMode& m : pencil.modes) init.push_back({m.natural_frequency_rad_s, m.damping_ratio});
  // A real pole (a servo loop's tail) enters the model as a heavily damped pair: over its short
  // life that is a sum of decaying exponentials, and the gate reports it as a transient.
  constexpr double kTransientDamping = 0.99;
  for (std::size_t i = 0; i < pencil.transient_rates.size() && i < 2; ++i)
    init.push_back({pencil.transient_rates[i] / kTransientDamping, kTransientDamping});
  const Context ctx{&options, band, est.quantization_step, {}, whole.time_s, runs};
  const DecayView view = view_of(decay);
  Outcome out = fit_with_noise(std::span<const DecayView>(&view, 1), init, ctx);
  // Only windows the linear model fails pay for the second fit.
  if (out.reason && out.model_mismatch && ctx.options->confidence.fit_amplitude_dependence) {
    Outcome chirped = fit_chirped(view, out, ctx);
    // Where the failed fit holds a fading partner (see fading_partner), the chirp in its place.
    if (const auto k = chirped.reason ? fading_partner(out) : std::nullopt) {
      Outcome instead = fit_chirped(view, out, ctx, *k);
      if (!instead.reason) {
        absorb_partner(instead.modes, out, *k);
        chirped = std::move(instead);
      }
    }
    if (!chirped.reason) {
      out = std::move(chirped);
    } else {
      out.detail += fmt::format("; amplitude-dependent refit: {}", chirped.detail);
    }
  }
  // Still refused for the residuals' structure: if the loud part alone passes as a linear
  // decay, the ringing changes as it fades (backlash, friction) or something slow under it is
  // not modelled (over the short loud part a servo tail passes for drift): causes the user can
  // act on, where "not white" would send them looking for noise. Still refused: no one
  // frequency holds over the decay (backlash 10 µm: the loud part 4 % below the linear mode).
  std::optional<std::string> nonlinear;
  if (out.reason && out.model_mismatch && !out.fit.modes.empty() &&
      ctx.options->confidence.check_amplitude_spread) {
    const DampedMode* dominant = nullptr;
    double energy = -1.0;
    for (std::size_t m = 0; m < out.fit.modes.size() && m < out.stats.mode_energy.size(); ++m)
      if (out.fit.modes[m].damping_ratio < 0.9 && out.stats.mode_energy[m] > energy) {
        energy = out.stats.mode_energy[m];
        dominant = &out.fit.modes[m];
      }
    const std::size_t split =
        dominant ? loud_part(decay, *dominant, ctx.options->segmentation.min_samples) : 0;
    if (split > 0) {
      const std::span<const double> t(decay.time_s), v(decay.value);
      const DecayView head{decay.start_s, t.first(split), v.first(split)};
      const Outcome loud = fit_with_noise(std::span<const DecayView>(&head, 1), out.fit.modes, ctx);
      if (!loud.reason && !loud.modes.empty()) {
        const ModeEstimate& m = loud.modes.front();
        nonlinear = fmt::format(
            "the decay's loud part ({:.3g} s, until the ring falls to a third) is a linear mode "
            "at {:.4g} ± {:.2g} Hz, ζ {:.3g}, but the whole decay is not ({}): the ringing "
            "changes as it fades (backlash, friction or a nonlinear coupling), or a slow "
            "motion under it is not modelled (a servo loop's tail without feedforward)",
            decay.time_s[split - 1] - decay.start_s, m.frequency_hz, m.frequency_std_hz,
            m.damping_ratio, out.detail.substr(0, out.detail.find(';')));
      }
    }
  }
  est.noise_std = std::sqrt(out.fit.noise_variance);
  est.noise = out.noise;
  est.disturbances = out.disturbances;
  est.f_statistic = out.f_statistic;
  est.f_threshold = out.f_thr;
  est.quantization_limited = out.quantization_limited;
  est.uncertainty_widening = out.widening;
  est.fit.modes = out.fit.modes;
  if (!out.fit.windows.empty()) est.fit.coefficients = out.fit.windows[0];
  // Bad data first: a spike also spoils whiteness or the F test, and the reason should say so.
  if (auto spikes = check_outliers(decay, out, est.quantization_step)) {
    est.rejection = std::move(spikes);
    return est;
  }
  if (nonlinear) {
    est.rejection = RejectedWindow{decay.start_s, RejectionReason::nonlinear, std::move(*nonlinear)};
    return est;
  }
  if (out.reason) {
    est.rejection = RejectedWindow{decay.start_s, *out.reason, out.detail};
    return est;
  }
  est.modes = out.modes;
  if (ctx.options->confidence.check_amplitude_spread) amplitude_spread(decay, out, ctx, est.modes);
  // A fading partner (see fading_partner) beside the strongest mode: the amplitude-dependent fit
  // of the stronger in place of the weaker has as many parameters, so the smaller residual
  // decides (Δχ² 11-67 in hardening-2pct's windows). A real neighbour that fades within a few
  // cycles fits the chirp about as well (Δχ² 1-11 for it): in one decay the two look alike, and
  // the band that the amplitude-dependent mode reports holds both, so the shaper designed for it
  // covers both.
  const std::optional<std::size_t> k = fading_partner(out);
  if (!ctx.options->confidence.fit_amplitude_dependence || !k) return est;
  Outcome chirped = fit_chirped(view, out, ctx, *k);
  if (chirped.reason) return est;
  absorb_partner(chirped.modes, out, *k);
  est.modes = std::move(chirped.modes);
  est.fit.modes = chirped.fit.modes;
  if (!chirped.fit.windows.empty()) est.fit.coefficients = chirped.fit.windows[0];
  return est;
}

namespace {

// A mode whose frequency moves with the axis position (a stiffness that changes along the
// travel): weighted least squares of the window frequencies against the rest position, kept
// when the slope explains the spread that a constant cannot (Δχ² > 15, 1 dof) and what is
// left is consistent with the windows' own uncertainty.
// A quantity's line over the travel at its two ends (the lower, the higher, with their σ), and
// the windows' own extremes ∓ 2σ (σ scaled by the line's Birge ratio).
struct EndRange {
  double lo = 0.0, hi = 0.0, lo_std = 0.0, hi_std = 0.0;
  double observed_lo = 0.0, observed_hi = 0.0;
  double scale = 1.0;  // the Birge ratio the σ were scaled by: the windows' own σ are short by it
  double slope = 0.0, slope_std = 0.0;
  // The design's range: both ends ± 2σ and every window's value ± 2σ.
  double design_lo() const { return std::min(lo - 2.0 * lo_std, observed_lo); }
  double design_hi() const { return std::max(hi + 2.0 * hi_std, observed_hi); }
};

struct PositionFit {
  EndRange frequency;  // Hz
  EndRange damping;    // ζ's line over the same positions (whether or not its slope stands out)
  double position_lo = 0.0, position_hi = 0.0;
  double amplitude = 0.0;  // mean over the windows
};

// A weighted line y = a + b·(x − x̄) through the windows' values, σ scaled by the Birge ratio
// of its residuals when above 1 (as for the frequency), compared with the weighted constant.
struct LineFit {
  double xm = 0.0, ym = 0.0, slope = 0.0, sw = 0.0, sxx = 0.0;
  double chi_const = 0.0, chi_line = 0.0, scale = 1.0;
  bool line_ok = false;  // sxx > 0
  std::pair<double, double> at(double x) const {
    return {ym + slope * (x - xm), scale * std::sqrt(1.0 / sw + (x - xm) * (x - xm) / sxx)};
  }
};

LineFit weighted_line(std::span<const double> x, std::span<const double> y, std::span<const double> y_std) {
  const std::size_t n = y.size();
  LineFit l;
  double sx = 0.0, sy = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = 1.0 / (y_std[i] * y_std[i]);
    l.sw += w;
    sx += w * x[i];
    sy += w * y[i];
  }
  l.xm = sx / l.sw;
  l.ym = sy / l.sw;
  double sxy = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = 1.0 / (y_std[i] * y_std[i]);
    l.sxx += w * (x[i] - l.xm) * (x[i] - l.xm);
    sxy += w * (x[i] - l.xm) * (y[i] - l.ym);
    l.chi_const += w * (y[i] - l.ym) * (y[i] - l.ym);
  }
  l.line_ok = l.sxx > 0.0;
  if (!l.line_ok) return l;
  l.slope = sxy / l.sxx;
  for (std::size_t i = 0; i < n; ++i) {
    const double r = y[i] - l.ym - l.slope * (x[i] - l.xm);
    l.chi_line += r * r / (y_std[i] * y_std[i]);
  }
  l.scale = std::sqrt(std::max(1.0, l.chi_line / std::max(static_cast<double>(n) - 2.0, 1.0)));
  return l;
}

EndRange ends_of(const LineFit& l, double x_lo, double x_hi, std::span<const double> y,
                 std::span<const double> y_std) {
  EndRange r;
  r.scale = l.scale;
  r.slope = l.slope;
  r.slope_std = l.scale * std::sqrt(1.0 / l.sxx);
  auto [y1, s1] = l.at(x_lo);
  auto [y2, s2] = l.at(x_hi);
  r.lo = std::min(y1, y2);
  r.hi = std::max(y1, y2);
  r.lo_std = y1 <= y2 ? s1 : s2;
  r.hi_std = y1 <= y2 ? s2 : s1;
  r.observed_lo = 1e300;
  r.observed_hi = -1e300;
  for (std::size_t i = 0; i < y.size(); ++i) {
    r.observed_lo = std::min(r.observed_lo, y[i] - 2.0 * l.scale * y_std[i]);
    r.observed_hi = std::max(r.observed_hi, y[i] + 2.0 * l.scale * y_std[i]);
  }
  return r;
}

std::optional<PositionFit> position_law(std::span<const double> position, std::span<const double> f,
                                        std::span<const double> f_std, std::span<const double> z,
                                        std::span<const double> z_std) {
  const std::size_t n = f.size();
  if (n < 3) return std::nullopt;
  const LineFit fl = weighted_line(position, f, f_std);
  if (!fl.line_ok) return std::nullopt;
  // The windows may scatter about the line more than their σ says (as about a constant in
  // combine_windows): their σ are scaled by the Birge ratio S of the line's residuals when it is
  // above 1, and the line must still beat the constant by Δχ² > 15 on that scale. Requiring
  // the residuals to be consistent with the unscaled σ refused the law of position-15pct on
  // 2 of 5 seeds once the servo tail was modelled (S ≈ 2.5: the far-end windows scatter 3× their
  // σ), and a 33.21 Hz estimate was reported for a mode that moves over 33.21-37.73 Hz. Beyond
  // S = 5 the frequencies do not follow a line.
  const double scale = fl.scale;
  if (!((fl.chi_const - fl.chi_line) / (scale * scale) > 15.0) || !(scale <= 5.0)) return std::nullopt;
  PositionFit law;
  law.position_lo = *std::min_element(position.begin(), position.end());
  law.position_hi = *std::max_element(position.begin(), position.end());
  law.frequency = ends_of(fl, law.position_lo, law.position_hi, f, f_std);
  // ζ: a mode that moves with the position may change its damping too (a loaded carriage:
  // position-15pct goes from 0.0313 to 0.0394), so ζ gets the same kind of line, whether or not
  // its slope stands out: the mean's σ alone (0.035 % on position-0.2pct) says nothing of ζ at
  // the ends of the travel, where the truth was 0.3 % off it.
  const LineFit zl = weighted_line(position, z, z_std);
  law.damping = ends_of(zl, law.position_lo, law.position_hi, z, z_std);  // the same positions: a line
  return law;
}

// The windows scatter more than their σ says by these Birge ratios (frequency, ζ): each
// window's own estimate of the mode in [lo_hz, hi_hz] (within 10 %) gets its σ widened by as
// much, as the combined estimate's are, so that a window's z-score is as honest as the mode's.
// That takes the excess scatter for the windows' own error (encoder rounding, an unmodelled
// trace of friction: 1.2-2.5× on the scenario library, where the truth at a position does not
// change). Beyond kMaxWindowWidening it is the mode that changes from move to move (a window
// resolving 0.002 % while the moves differ by 0.05 %: 25×), each window's σ is honest about its
// own move, and only the combined estimate is widened.
constexpr double kMaxWindowWidening = 3.0;

void widen_window_estimates(std::vector<WindowEstimate>& windows, double lo_hz, double hi_hz, double rf,
                            double rz) {
  rf = rf > 1.0 && rf <= kMaxWindowWidening ? rf : 1.0;
  rz = rz > 1.0 && rz <= kMaxWindowWidening ? rz : 1.0;
  if (rf == 1.0 && rz == 1.0) return;
  for (WindowEstimate& w : windows) {
    for (ModeEstimate& m : w.modes) {
      if (!(m.frequency_hz > lo_hz / 1.1 && m.frequency_hz < hi_hz * 1.1)) continue;
      scale_sigma(m, rf, rz);
    }
  }
}

// The windows' estimates of the mode near f_hz combined: the weighted mean, its σ widened by the
// Birge ratio √(χ²/dof) whenever it is above 1 (the Particle Data Group's scale factor). The
// windows are repeated measurements of one mode: when they scatter more than their σ says,
// those σ are too small. Widening only beyond the 99.9 % quantile of χ² left the clean
// baseline of the scenario library (1 µm encoder, 0.2 µm noise: rounding correlated with the
// signal) with ratios of 1.2-1.9 unwidened and z-scores spread 1.4× wider than σ (72-80 % within
// ±2 over 20 seeds). nullopt when fewer than `min_windows` windows hold it. *widening gets the
// two ratios.
// A mode reported over a band of (undamped) frequencies [lo, hi]: frequency_hz its geometric
// middle and σ a third of the wider half, so that ±3σ covers the band for every design.
void design_for_band(ModeEstimate& e, double lo_hz, double hi_hz) {
  e.frequency_hz = std::sqrt(std::max(lo_hz, 1e-9) * hi_hz);
  e.frequency_std_hz = std::max(hi_hz - e.frequency_hz, e.frequency_hz - lo_hz) / 3.0;
}

// The weighted mean (weights 1/σ²) of a quantity over window estimates, its σ, and the Birge
// ratio of their scatter (1 when they agree within their σ).
template <typename Value, typename Std>
std::tuple<double, double, double> weighted_mean(std::span<const ModeEstimate* const> near, Value value,
                                                 Std stdev) {
  double sw = 0.0, sx = 0.0;
  for (const ModeEstimate* e : near) {
    const double w = 1.0 / (stdev(*e) * stdev(*e));
    sw += w;
    sx += w * value(*e);
  }
  const double mean = sx / sw;
  double chi2 = 0.0;
  for (const ModeEstimate* e : near) chi2 += std::pow((value(*e) - mean) / stdev(*e), 2);
  const double dof = static_cast<double>(near.size()) - 1.0;
  const double ratio = dof >= 1.0 && chi2 > dof ? std::sqrt(chi2 / dof) : 1.0;
  return {mean, std::sqrt(1.0 / sw), ratio};
}

// The windows of a mode whose frequency moves with the amplitude, each with its own backbone
// (small-amplitude) frequency, ζ and band over its decay; the bands differ with each move's
// amplitude, so no joint fit of one (ω, ζ) explains them. The backbone and ζ are the windows'
// weighted means (σ scaled by the Birge ratio); the band reaches from the lowest window's
// frequency to the highest's; and, as for a law in position, frequency_hz is the geometric
// middle of the band widened by 2σ on each side (as an undamped frequency) and its σ a third of
// the half-width, so that ±3σ covers the band for every design.
ModeEstimate combine_amplitude_dependent(std::span<const ModeEstimate* const> windows) {
  const auto [f0, f0s, rf] = weighted_mean(windows, [](const ModeEstimate& e) { return e.small_amplitude_frequency_hz; },
                                           [](const ModeEstimate& e) { return e.small_amplitude_frequency_std_hz; });
  const auto [z, zs, rz] = weighted_mean(windows, [](const ModeEstimate& e) { return e.damping_ratio; },
                                         [](const ModeEstimate& e) { return e.damping_ratio_std; });
  const auto [b, bs, rb] = weighted_mean(windows, [](const ModeEstimate& e) { return e.chirp_rad; },
                                         [](const ModeEstimate& e) { return e.chirp_std_rad; });
  // The windows' spread between models is a bias: their RMS, not reduced by their number.
  double sf = 0.0, sz = 0.0;
  for (const ModeEstimate* e : windows) {
    sf += e->amplitude_spread_hz * e->amplitude_spread_hz / static_cast<double>(windows.size());
    sz += e->amplitude_spread_damping * e->amplitude_spread_damping / static_cast<double>(windows.size());
  }
  ModeEstimate m;
  m.amplitude_dependent = true;
  m.amplitude_spread_hz = std::sqrt(sf);
  m.amplitude_spread_damping = std::sqrt(sz);
  m.small_amplitude_frequency_hz = f0;
  m.small_amplitude_frequency_std_hz = std::hypot(f0s * rf, m.amplitude_spread_hz);
  m.damping_ratio = z;
  m.damping_ratio_std = std::hypot(zs * rz, m.amplitude_spread_damping);
  m.chirp_rad = b;
  m.chirp_std_rad = bs * rb;
  const ModeEstimate* lo = windows.front();
  const ModeEstimate* hi = windows.front();
  for (const ModeEstimate* e : windows) {
    if (e->band_lo_hz < lo->band_lo_hz) lo = e;
    if (e->band_hi_hz > hi->band_hi_hz) hi = e;
    m.amplitude += e->amplitude / static_cast<double>(windows.size());
  }
  m.band_lo_hz = lo->band_lo_hz;
  m.band_lo_std_hz = lo->band_lo_std_hz;
  m.band_hi_hz = hi->band_hi_hz;
  m.band_hi_std_hz = hi->band_hi_std_hz;
  const double bz = std::sqrt(std::max(1.0 - z * z, 1e-12));
  design_for_band(m, (m.band_lo_hz - 2.0 * m.band_lo_std_hz) / bz, (m.band_hi_hz + 2.0 * m.band_hi_std_hz) / bz);
  const double w = kTwoPi * m.frequency_std_hz;
  m.covariance << w * w, 0.0, 0.0, m.damping_ratio_std * m.damping_ratio_std;
  return m;
}

std::optional<ModeEstimate> combine_windows(const std::vector<DecayEstimate>& estimates,
                                            const std::vector<bool>& consistent, double f_hz,
                                            std::size_t min_windows,
                                            std::pair<double, double>* widening = nullptr) {
  std::vector<const ModeEstimate*> near;
  for (std::size_t w = 0; w < estimates.size(); ++w) {
    if (!consistent[w]) continue;
    for (const ModeEstimate& e : estimates[w].modes)
      if (std::abs(std::log(e.frequency_hz / f_hz)) < 0.1) {
        near.push_back(&e);
        break;
      }
  }
  if (near.size() < std::max<std::size_t>(min_windows, 1)) return std::nullopt;
  const auto [f, fs, rf] = weighted_mean(near, [](const ModeEstimate& e) { return e.frequency_hz; },
                                         [](const ModeEstimate& e) { return e.frequency_std_hz; });
  const auto [z, zs, rz] = weighted_mean(near, [](const ModeEstimate& e) { return e.damping_ratio; },
                                         [](const ModeEstimate& e) { return e.damping_ratio_std; });
  ModeEstimate m;
  m.frequency_hz = f;
  m.frequency_std_hz = fs * rf;
  m.damping_ratio = z;
  m.damping_ratio_std = zs * rz;
  for (const ModeEstimate* e : near) m.amplitude += e->amplitude / static_cast<double>(near.size());
  const double w = kTwoPi * m.frequency_std_hz;
  m.covariance << w * w, 0.0, 0.0, m.damping_ratio_std * m.damping_ratio_std;
  if (widening) *widening = {rf, rz};
  return m;
}

// Agreement across windows and the joint fit. `estimates` are confident window estimates;
// those whose fit.decay holds samples may enter the joint fit.
IdentificationResult combine(std::vector<DecayEstimate>& estimates,
                             RejectionLog rejected, std::size_t seen,
                             std::size_t moves, const IdentificationOptions& options) {
  IdentificationResult result;
  result.windows_seen = seen;
  result.moves = moves;
  for (const DecayEstimate& e : estimates)
    result.window_estimates.push_back({e.start_s, e.fit.decay.rest_position, e.modes, e.noise.order(), true});
  // The rejected windows into the result, in time order.
  auto keep_rejections = [&] {
    result.windows_rejected_total = rejected.total();
    for (std::size_t k = 0; k < kRejectionReasonCount; ++k)
      result.rejections_by_reason[k] = rejected.count(static_cast<RejectionReason>(k));
    const std::size_t left_out = rejected.left_out();
    result.windows_rejected = rejected.take_kept();
    if (left_out > 0) {
      result.notes.push_back(fmt::format(
          "{} windows were rejected; the details of the first {} are kept "
          "(max_rejected_windows_kept), {} left out",
          rejected.total(), result.windows_rejected.size(), left_out));
    }
  };
  // A nonlinearity's spread (amplitude_spread) is the same bias in every window of a mode: the
  // combined σ gets the windows' RMS spread in quadrature, not reduced by their number. And
  // the windows' splits together (their weighted mean, signed) tell a bias that no window
  // alone does: where that mean is beyond 3σ of itself it is the spread, if the larger.
  // (everything-together's friction axes: 44 -> 49 of 70 z within ±2; a chirp β = 0.01 in 8
  // windows: ±3σ covers in 9 of 12 trials, 6 with the RMS alone.)
  auto add_amplitude_spread = [&] {
    for (ModeEstimate& m : result.modes) {
      if (m.amplitude_dependent) continue;
      double sf = 0.0, sz = 0.0;
      std::size_t n = 0;
      // Σ w, Σ w x of the splits, frequency and damping.
      double wf = 0.0, xf = 0.0, wz = 0.0, xz = 0.0;
      for (const WindowEstimate& w : result.window_estimates) {
        if (!w.consistent) continue;
        for (const ModeEstimate& e : w.modes)
          if (std::abs(std::log(e.frequency_hz / m.frequency_hz)) < 0.1) {
            sf += e.amplitude_spread_hz * e.amplitude_spread_hz;
            sz += e.amplitude_spread_damping * e.amplitude_spread_damping;
            if (e.amplitude_split_hz_std > 0.0) {
              const double k = 1.0 / (e.amplitude_split_hz_std * e.amplitude_split_hz_std);
              wf += k, xf += k * e.amplitude_split_hz;
            }
            if (e.amplitude_split_damping_std > 0.0) {
              const double k = 1.0 / (e.amplitude_split_damping_std * e.amplitude_split_damping_std);
              wz += k, xz += k * e.amplitude_split_damping;
            }
            ++n;
            break;
          }
      }
      if (n == 0) continue;
      auto pooled = [](double rms, double w, double x) {
        return w > 0.0 && std::abs(x / w) > 3.0 / std::sqrt(w) ? std::max(rms, std::abs(x / w)) : rms;
      };
      m.amplitude_spread_hz = pooled(std::sqrt(sf / static_cast<double>(n)), wf, xf);
      m.amplitude_spread_damping = pooled(std::sqrt(sz / static_cast<double>(n)), wz, xz);
      if (m.amplitude_spread_hz == 0.0 && m.amplitude_spread_damping == 0.0) continue;
      const double rf = std::hypot(m.frequency_std_hz, m.amplitude_spread_hz) / m.frequency_std_hz;
      const double rz = std::hypot(m.damping_ratio_std, m.amplitude_spread_damping) / m.damping_ratio_std;
      scale_sigma(m, rf, rz);
      result.notes.push_back(fmt::format(
          "the mode at {:.4g} Hz rings at another frequency or damping at large amplitude than at "
          "small (friction, backlash or a nonlinear coupling): σ widened ×{:.2f} (frequency) and "
          "×{:.2f} (damping) by the spread between the decays' two parts",
          m.frequency_hz, rf, rz));
    }
  };
  // Without one joint model, the plots show each kept window with its own fit.
  auto own_fits = [&] {
    result.fits.clear();
    for (std::size_t w = 0; w < estimates.size(); ++w)
      if (result.window_estimates[w].consistent && !estimates[w].fit.decay.time_s.empty())
        result.fits.push_back(estimates[w].fit);
  };
  auto finish_without = [&](std::string why) {
    result.no_confidence_reason = std::move(why);
    keep_rejections();
    return result;
  };
  if (estimates.empty()) {
    if (seen == 0) {
      return finish_without(moves == 0 ? "no moves: the target never changes"
                                       : "no free decay after a move");
    }
    std::map<std::string_view, std::size_t> counts;
    for (std::size_t k = 0; k < kRejectionReasonCount; ++k) {
      const auto reason = static_cast<RejectionReason>(k);
      if (rejected.count(reason) > 0) counts[to_string(reason)] = rejected.count(reason);
    }
    std::string summary;
    for (const auto& [name, count] : counts)
      summary += fmt::format("{}{} {}", summary.empty() ? "" : ", ", count, name);
    const RejectedWindow* earliest = rejected.earliest();
    std::string first = earliest ? fmt::format("; first: {}", earliest->detail) : "";
    return finish_without(fmt::format("no window holds a confident mode ({} windows: {}){}", seen,
                                      summary, first));
  }

  // Cluster all window modes by frequency (within 10 %).
  struct Member {
    std::size_t window;
    const ModeEstimate* mode;
  };
  std::vector<Member> all;
  for (std::size_t w = 0; w < estimates.size(); ++w)
    for (const auto& m : estimates[w].modes) all.push_back({w, &m});
  std::sort(all.begin(), all.end(), [](const Member& a, const Member& b) {
    return a.mode->frequency_hz < b.mode->frequency_hz;
  });
  std::vector<std::vector<Member>> clusters;
  for (const Member& m : all) {
    if (clusters.empty() ||
        std::log(m.mode->frequency_hz / clusters.back().back().mode->frequency_hz) > 0.1) {
      clusters.emplace_back();
    }
    clusters.back().push_back(m);
  }
  // A mode that moves along the travel by more than the clustering's 10 % splits in two
  // clusters, one per end: neighbouring clusters (within 35 %) with no window in common are
  // one mode when one line in position explains them both.
  for (std::size_t c = 0; c + 1 < clusters.size();) {
    auto& a = clusters[c];
    auto& b = clusters[c + 1];
    bool shared = false;
    for (const Member& x : a)
      for (const Member& y : b) shared |= x.window == y.window;
    const bool near = std::log(b.front().mode->frequency_hz / a.back().mode->frequency_hz) < 0.35;
    if (!shared && near) {
      std::vector<double> x, f, fs, z, zs;
      for (const auto* cl : {&a, &b})
        for (const Member& m : *cl) {
          x.push_back(estimates[m.window].fit.decay.rest_position);
          f.push_back(m.mode->frequency_hz);
          fs.push_back(m.mode->frequency_std_hz);
          z.push_back(m.mode->damping_ratio);
          zs.push_back(m.mode->damping_ratio_std);
        }
      if (position_law(x, f, fs, z, zs)) {
        a.insert(a.end(), b.begin(), b.end());
        clusters.erase(clusters.begin() + static_cast<std::ptrdiff_t>(c + 1));
        continue;
      }
    }
    ++c;
  }
  std::vector<bool> consistent(estimates.size(), true);
  const double n_windows = static_cast<double>(estimates.size());
  // A window whose dominant mode is in a cluster most windows do not share is inconsistent.
  for (const auto& c : clusters) {
    std::vector<bool> in(estimates.size(), false);
    for (const Member& m : c) in[m.window] = true;
    const double support = static_cast<double>(std::count(in.begin(), in.end(), true));
    if (support * 2.0 < n_windows) {
      for (const Member& m : c) {
        if (m.mode == &estimates[m.window].modes.front() && consistent[m.window]) {
          consistent[m.window] = false;
          rejected.add(RejectedWindow{
              estimates[m.window].start_s, RejectionReason::inconsistent,
              fmt::format("dominant mode at {:.3f} Hz seen in only {} of {} windows",
                          m.mode->frequency_hz, support, estimates.size())});
        }
      }
    }
  }
  // χ² agreement within each majority cluster; drop the worst outlier until it passes.
  const ConfidenceOptions& conf = options.confidence;
  std::vector<DampedMode> init;
  std::vector<double> init_weight;
  // Clusters whose frequency follows the position: reported from the law, not jointly fitted.
  std::vector<std::pair<PositionFit, double>> laws;  // with the cluster's contribution
  // Clusters most of whose windows ring at an amplitude-dependent frequency: reported from
  // those windows, not jointly fitted.
  std::vector<std::pair<ModeEstimate, double>> amplitude_modes;  // with the cluster's contribution
  for (auto& c : clusters) {
    {
      std::vector<const ModeEstimate*> chirped;
      std::size_t live = 0;
      double weight = 0.0;
      for (const Member& m : c) {
        if (!consistent[m.window]) continue;
        ++live;
        if (m.mode->amplitude_dependent) {
          chirped.push_back(m.mode);
          weight += m.mode->contribution;
        }
      }
      if (chirped.size() >= 2 && chirped.size() * 2 > live) {
        amplitude_modes.emplace_back(combine_amplitude_dependent(chirped), weight);
        continue;
      }
    }
    {
      std::vector<double> x, f, fs, z, zs;
      double weight = 0.0, amplitude = 0.0;
      for (const Member& m : c) {
        if (!consistent[m.window]) continue;
        x.push_back(estimates[m.window].fit.decay.rest_position);
        f.push_back(m.mode->frequency_hz);
        fs.push_back(m.mode->frequency_std_hz);
        z.push_back(m.mode->damping_ratio);
        zs.push_back(m.mode->damping_ratio_std);
        weight += m.mode->contribution;
        amplitude += m.mode->amplitude;
      }
      if (auto law = position_law(x, f, fs, z, zs)) {
        law->amplitude = amplitude / static_cast<double>(x.size());
        laws.emplace_back(*law, weight);
        continue;
      }
    }
    for (;;) {
      std::vector<const Member*> live;
      for (const Member& m : c)
        if (consistent[m.window]) live.push_back(&m);
      if (live.size() * 2 < static_cast<std::size_t>(std::count(consistent.begin(), consistent.end(), true)) ||
          live.empty())
        break;
      double wf = 0.0, sf = 0.0, wz = 0.0, sz = 0.0;
      auto var_f = [&](const ModeEstimate& e, double mean) {
        return e.frequency_std_hz * e.frequency_std_hz +
               std::pow(conf.agreement_frequency_tolerance * mean, 2);
      };
      auto var_z = [&](const ModeEstimate& e, double mean) {
        return e.damping_ratio_std * e.damping_ratio_std +
               std::pow(conf.agreement_damping_tolerance * mean, 2);
      };
      double mf0 = 0.0, mz0 = 0.0;
      for (const Member* m : live) {
        mf0 += m->mode->frequency_hz;
        mz0 += m->mode->damping_ratio;
      }
      mf0 /= static_cast<double>(live.size());
      mz0 /= static_cast<double>(live.size());
      for (const Member* m : live) {
        const double a = 1.0 / var_f(*m->mode, mf0);
        const double b = 1.0 / var_z(*m->mode, mz0);
        wf += a;
        sf += a * m->mode->frequency_hz;
        wz += b;
        sz += b * m->mode->damping_ratio;
      }
      const double mf = sf / wf;
      const double mz = sz / wz;
      double chi2 = 0.0;
      double worst = 0.0;
      const Member* worst_m = nullptr;
      for (const Member* m : live) {
        const double df = std::pow(m->mode->frequency_hz - mf, 2) / var_f(*m->mode, mf);
        const double dz = std::pow(m->mode->damping_ratio - mz, 2) / var_z(*m->mode, mz);
        chi2 += df + dz;
        if (df + dz > worst) {
          worst = df + dz;
          worst_m = m;
        }
      }
      const double dof = 2.0 * (static_cast<double>(live.size()) - 1.0);
      if (live.size() < 2 || chi2 <= chi2_quantile_999(std::max(dof, 1.0))) {
        init.push_back(DampedMode{kTwoPi * mf, mz});
        double weight = 0.0;
        for (const Member* m : live) weight += m->mode->contribution;
        init_weight.push_back(weight);
        break;
      }
      consistent[worst_m->window] = false;
      rejected.add(RejectedWindow{
          estimates[worst_m->window].start_s, RejectionReason::inconsistent,
          fmt::format("mode at {:.3f} Hz, ζ = {:.4f} disagrees with the other windows "
                      "({:.3f} Hz, ζ = {:.4f}; χ² {:.3g})",
                      worst_m->mode->frequency_hz, worst_m->mode->damping_ratio, mf, mz, worst)});
    }
  }
  const std::size_t n_consistent = static_cast<std::size_t>(std::count(consistent.begin(), consistent.end(), true));
  for (std::size_t w = 0; w < estimates.size(); ++w) result.window_estimates[w].consistent = consistent[w];
  if (n_consistent * 2 < estimates.size() || (init.empty() && laws.empty() && amplitude_modes.empty())) {
    return finish_without(fmt::format(
        "the windows disagree: only {} of {} confident windows are consistent with each other",
        n_consistent, estimates.size()));
  }
  if (!laws.empty() || !amplitude_modes.empty()) {
    // A mode moves along the travel or with the amplitude: one joint fit would refuse windows
    // that disagree by design. Each mode is reported from its windows; a moving one covers its
    // band by ±3σ.
    double total = 0.0;
    for (const auto& [law, weight] : laws) total += weight;
    for (const auto& [mode, weight] : amplitude_modes) total += weight;
    for (const double w : init_weight) total += w;
    for (auto& [e, weight] : amplitude_modes) {
      e.contribution = total > 0.0 ? weight / total : 0.0;
      result.notes.push_back(fmt::format(
          "the mode at {:.4g} Hz (small amplitude) rings {} as its amplitude grows: from {:.4g} to "
          "{:.4g} Hz over the decays seen (a {} coupling, or a weak neighbour that fades within a "
          "few cycles: in one decay the two look alike); its σ covers that band",
          e.small_amplitude_frequency_hz, e.chirp_rad > 0.0 ? "faster" : "slower", e.band_lo_hz,
          e.band_hi_hz, e.chirp_rad > 0.0 ? "hardening" : "softening"));
      result.modes.push_back(std::move(e));
    }
    for (const auto& [law, weight] : laws) {
      ModeEstimate e;
      e.position_dependent = true;
      e.position_slope_hz_per_unit = law.frequency.slope;
      e.position_slope_std_hz_per_unit = law.frequency.slope_std;
      e.position_lo = law.position_lo;
      e.position_hi = law.position_hi;
      e.band_lo_hz = law.frequency.lo;
      e.band_hi_hz = law.frequency.hi;
      e.band_lo_std_hz = law.frequency.lo_std;
      e.band_hi_std_hz = law.frequency.hi_std;
      // The design band holds the line's ends and every window's own estimate (a frequency
      // that is not quite linear in position), each widened by 2σ.
      design_for_band(e, law.frequency.design_lo(), law.frequency.design_hi());
      // As for the frequency, ζ ± 3σ covers the line's ends ± 2σ and every window's own ζ ± 2σ.
      e.damping_band_lo = law.damping.lo;
      e.damping_band_hi = law.damping.hi;
      e.damping_band_lo_std = law.damping.lo_std;
      e.damping_band_hi_std = law.damping.hi_std;
      e.damping_slope_per_unit = law.damping.slope;
      e.damping_slope_std_per_unit = law.damping.slope_std;
      const double zlo = std::max(0.0, law.damping.design_lo());
      const double zhi = law.damping.design_hi();
      e.damping_ratio = 0.5 * (zlo + zhi);
      e.damping_ratio_std = (zhi - zlo) / 6.0;
      e.amplitude = law.amplitude;
      const double w = kTwoPi * e.frequency_std_hz;
      e.covariance << w * w, 0.0, 0.0, e.damping_ratio_std * e.damping_ratio_std;
      e.contribution = total > 0.0 ? weight / total : 0.0;
      widen_window_estimates(result.window_estimates, law.frequency.lo, law.frequency.hi, law.frequency.scale,
                             law.damping.scale);
      result.modes.push_back(e);
      result.notes.push_back(fmt::format(
          "the mode at {:.4g}-{:.4g} Hz moves with the axis position ({:+.4g} ± {:.2g} Hz per unit "
          "over positions {:.4g} to {:.4g}); its σ covers that band",
          law.frequency.lo, law.frequency.hi, law.frequency.slope, law.frequency.slope_std, law.position_lo,
          law.position_hi));
      result.notes.push_back(fmt::format(
          "its damping ratio over those positions: {:.4g} to {:.4g} ({:+.3g} ± {:.2g} per unit); "
          "its σ covers that band",
          law.damping.lo, law.damping.hi, law.damping.slope, law.damping.slope_std));
    }
    for (std::size_t i = 0; i < init.size(); ++i) {
      // The other modes: the weighted mean of their windows.
      auto e = combine_windows(estimates, consistent, init[i].natural_frequency_rad_s / kTwoPi, 1);
      if (!e) continue;
      e->contribution = total > 0.0 ? init_weight[i] / total : 0.0;
      result.modes.push_back(*e);
    }
    std::sort(result.modes.begin(), result.modes.end(),
              [](const ModeEstimate& a, const ModeEstimate& b) { return a.contribution > b.contribution; });
    if (result.modes.size() > static_cast<std::size_t>(options.max_modes))
      result.modes.resize(static_cast<std::size_t>(options.max_modes));
    result.windows_used = n_consistent;
    own_fits();
    add_amplitude_spread();
    keep_rejections();
    return result;
  }
  // Modes by total contribution, at most max_modes.
  std::vector<std::size_t> order(init.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return init_weight[a] > init_weight[b]; });
  std::vector<DampedMode> joint_init;
  for (std::size_t i = 0; i < order.size() && joint_init.size() < static_cast<std::size_t>(options.max_modes); ++i)
    joint_init.push_back(init[order[i]]);

  // Joint fit over the consistent windows that kept their samples.
  std::vector<DecayView> views;
  std::vector<std::size_t> used;
  double q = 0.0;
  double min_dt = 1e300;
  for (std::size_t w = 0; w < estimates.size(); ++w) {
    if (!consistent[w] || estimates[w].fit.decay.time_s.empty()) continue;
    views.push_back(view_of(estimates[w].fit.decay));
    used.push_back(w);
    q = std::max(q, estimates[w].quantization_step);
    min_dt = std::min(min_dt, median_sample_period(estimates[w].fit.decay.time_s));
  }
  // The longest window first (the residual-mode search looks at the first).
  std::vector<std::size_t> idx(views.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::sort(idx.begin(), idx.end(), [&](auto a, auto b) { return views[a].time_s.size() > views[b].time_s.size(); });
  std::vector<DecayView> sorted_views;
  std::vector<std::size_t> sorted_used;
  for (const auto i : idx) {
    sorted_views.push_back(views[i]);
    sorted_used.push_back(used[i]);
  }
  const Context ctx{&options, band_for(options, min_dt), q};
  // The disturbances (persistent vibrations, servo tails) of the strongest window: the same
  // machine shows them after every move.
  const DecayEstimate* strongest = nullptr;
  for (std::size_t w : sorted_used)
    if (!strongest || estimates[w].f_statistic > strongest->f_statistic) strongest = &estimates[w];
  const std::size_t joint_modes = joint_init.size();  // the disturbances follow them
  if (strongest)
    for (const Disturbance& d : strongest->disturbances) joint_init.push_back(d.mode);
  Outcome out = fit_with_noise(sorted_views, joint_init, ctx);
  result.noise = out.noise;
  result.disturbances = out.disturbances;
  result.noise_std = std::sqrt(out.fit.noise_variance);
  result.quantization_step = q;
  result.quantization_limited = out.quantization_limited;
  for (std::size_t i = 0; i < sorted_used.size() && i < out.fit.windows.size(); ++i) {
    FittedWindow fw;
    fw.decay = estimates[sorted_used[i]].fit.decay;
    fw.modes = out.fit.modes;
    fw.coefficients = out.fit.windows[i];
    result.fits.push_back(std::move(fw));
  }
  if (out.reason && out.model_mismatch && n_consistent >= 3) {
    // The windows agree mode by mode but one set of (ω, ζ) does not explain them all: the mode
    // changes a little from move to move. Each mode from its windows, σ from their scatter.
    own_fits();
    for (std::size_t i = 0; i < joint_modes; ++i) {
      const double f0 = joint_init[i].natural_frequency_rad_s / kTwoPi;
      std::pair<double, double> r{1.0, 1.0};
      if (auto e = combine_windows(estimates, consistent, f0, 3, &r)) {
        widen_window_estimates(result.window_estimates, e->frequency_hz, e->frequency_hz, r.first, r.second);
        result.modes.push_back(*e);
        if (r.first > 1.0 || r.second > 1.0)
          result.notes.push_back(fmt::format(
              "the mode at {:.4g} Hz changes between moves more than each window's σ: its σ "
              "widened ×{:.2f} (frequency) and ×{:.2f} (damping) by the windows' scatter",
              e->frequency_hz, r.first, r.second));
      }
    }
    if (!result.modes.empty()) {
      double total = 0.0;
      for (const double w : init_weight) total += w;
      for (ModeEstimate& m : result.modes)
        for (std::size_t i = 0; i < init.size(); ++i)
          if (std::abs(std::log(m.frequency_hz * kTwoPi / init[i].natural_frequency_rad_s)) < 0.1)
            m.contribution = total > 0.0 ? init_weight[i] / total : 0.0;
      result.windows_used = n_consistent;
      result.notes.push_back(fmt::format(
          "one joint fit of {} windows was refused ({}): the modes are the windows' weighted "
          "means, σ from their scatter",
          sorted_views.size(), out.detail));
      add_amplitude_spread();
      keep_rejections();
      return result;
    }
  }
  if (out.reason) {
    return finish_without(fmt::format("the joint fit of {} windows was refused: {}",
                                      sorted_views.size(), out.detail));
  }
  result.modes = std::move(out.modes);
  result.windows_used = sorted_views.size();
  // The windows scatter more than their σ says (backlash, friction, a mode that changes a
  // little from move to move): the joint fit's σ, which assumes they do not, is widened by the
  // Birge ratio of the consistent windows' estimates.
  for (ModeEstimate& m : result.modes) {
    if (m.amplitude_dependent) continue;
    std::pair<double, double> r{1.0, 1.0};
    if (!combine_windows(estimates, consistent, m.frequency_hz, 3, &r) || (r.first <= 1.0 && r.second <= 1.0))
      continue;
    widen_window_estimates(result.window_estimates, m.frequency_hz, m.frequency_hz, r.first, r.second);
    scale_sigma(m, r.first, r.second);
    result.notes.push_back(fmt::format(
        "the mode at {:.4g} Hz changes between moves more than each window's σ: its σ widened "
        "×{:.2f} (frequency) and ×{:.2f} (damping) by the windows' scatter",
        m.frequency_hz, r.first, r.second));
  }
  if (n_consistent > sorted_views.size()) {
    result.notes.push_back(fmt::format(
        "{} more windows agreed but were not refitted (max_windows_in_fit = {})",
        n_consistent - sorted_views.size(), options.max_windows_in_fit));
  }
  if (out.quantization_limited) {
    result.notes.push_back(fmt::format(
        "quantization-limited: the signal spans few counts and the analog noise is below half "
        "a count (step {:.4g}); uncertainty widened ×{:.2f}",
        q, out.widening));
  }
  add_amplitude_spread();
  keep_rejections();
  return result;
}

// Keeps the samples of at most `keep` estimates, the ones with the largest F statistic.
void bound_memory(std::vector<DecayEstimate>& estimates, std::size_t keep) {
  std::size_t with = 0;
  std::size_t weakest = 0;
  double weakest_f = 1e300;
  for (std::size_t i = 0; i < estimates.size(); ++i) {
    if (estimates[i].fit.decay.time_s.empty()) continue;
    ++with;
    if (estimates[i].f_statistic < weakest_f) {
      weakest_f = estimates[i].f_statistic;
      weakest = i;
    }
  }
  if (with > keep) {
    // Release the storage: `v = {}` would pick assign(initializer_list) and keep the capacity
    // (40 KB per 2 s window, which made memory grow with the length of the log).
    FreeDecay& d = estimates[weakest].fit.decay;
    std::vector<double>().swap(d.time_s);
    std::vector<double>().swap(d.value);
  }
}

}  // namespace

IdentificationResult identify_decays(std::span<const FreeDecay> decays,
                                     const IdentificationOptions& options) {
  std::vector<DecayEstimate> estimates;
  RejectionLog rejected(options.max_rejected_windows_kept);
  for (const FreeDecay& d : decays) {
    DecayEstimate e = estimate_decay(d, options);
    if (e.confident()) {
      estimates.push_back(std::move(e));
      bound_memory(estimates, options.max_windows_in_fit);
    } else {
      rejected.add(std::move(*e.rejection));
    }
  }
  return combine(estimates, std::move(rejected), decays.size(), decays.size(), options);
}

StreamingIdentifier::StreamingIdentifier(IdentificationOptions options)
    : options_(std::move(options)),
      segmenter_(options_.segmentation),
      rejected_(options_.max_rejected_windows_kept) {
  std::string error;
  if (!options_.is_valid(&error)) throw shaping::InvalidArgument(error);
}

void StreamingIdentifier::push_target(double time_s, double target) {
  segmenter_.push_target(time_s, target);
  drain();
}

void StreamingIdentifier::push_measured(double time_s, double value) {
  if (options_.signal != Signal::measured) return;
  segmenter_.push_measured(time_s, value);
  drain();
}

void StreamingIdentifier::push_secondary(double time_s, double value) {
  if (options_.signal != Signal::secondary) return;
  segmenter_.push_measured(time_s, value);
  drain();
}

void StreamingIdentifier::drain() {
  // The segmenter's own rejections (too_short) too, as they come: 100k short moves kept
  // 100k of them until the end.
  if (segmenter_.rejected_pending() > 0) {
    for (RejectedWindow& r : segmenter_.take_rejected()) {
      ++segmenter_rejected_;
      rejected_.add(std::move(r));
    }
  }
  if (segmenter_.pending_windows() == 0) return;
  FreeDecay d;
  while (segmenter_.pop_window(d)) add(std::move(d));
}

void StreamingIdentifier::add(FreeDecay&& decay) {
  ++windows_seen_;
  DecayEstimate e = estimate_decay(decay, options_);
  if (e.confident()) {
    estimates_.push_back(std::move(e));
    bound_memory(estimates_, options_.max_windows_in_fit);
  } else {
    rejected_.add(std::move(*e.rejection));
  }
}

IdentificationResult StreamingIdentifier::finish() {
  segmenter_.finish();
  drain();
  // Windows the segmenter rejected (too short) were seen too.
  const std::size_t seen = windows_seen_ + segmenter_rejected_;
  IdentificationResult result =
      combine(estimates_, std::move(rejected_), seen, segmenter_.moves_seen(), options_);
  result.windows_cut = segmenter_.windows_cut();
  if (result.windows_cut > 0) {
    result.notes.push_back(fmt::format(
        "{} windows held more than {} samples within max_window_s ({} s): each was cut to its "
        "first {} samples (segmentation.max_window_samples)",
        result.windows_cut, options_.segmentation.max_window_samples,
        options_.segmentation.max_window_s, options_.segmentation.max_window_samples));
  }
  return result;
}

IdentificationResult identify(const Recording& recording, const IdentificationOptions& options) {
  StreamingIdentifier id(options);
  const bool secondary = options.signal == Signal::secondary;
  const TimeSeries* signal = secondary && recording.secondary ? &*recording.secondary : &recording.measured;
  std::size_t i = 0;
  std::size_t j = 0;
  while (i < recording.target.size() || j < signal->size()) {
    const bool take_target = j >= signal->size() ||
                             (i < recording.target.size() && recording.target.time_s[i] <= signal->time_s[j]);
    if (take_target) {
      id.push_target(recording.target.time_s[i], recording.target.value[i]);
      ++i;
    } else if (secondary) {
      id.push_secondary(signal->time_s[j], signal->value[j]);
      ++j;
    } else {
      id.push_measured(signal->time_s[j], signal->value[j]);
      ++j;
    }
  }
  return id.finish();
}

}  // namespace autoshaper::identification

namespace autoshaper::identification {

std::string_view to_string(ComponentKind kind) {
  switch (kind) {
    case ComponentKind::persistent: return "persistent vibration";
    case ComponentKind::transient: return "non-oscillating transient";
  }
  return "?";
}

double Disturbance::frequency_hz() const { return mode.natural_frequency_rad_s / (2.0 * std::numbers::pi); }

}  // namespace autoshaper::identification
