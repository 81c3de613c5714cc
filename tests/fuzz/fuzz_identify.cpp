// libFuzzer target: identification on arbitrary sample arrays: estimate_decay() on one window,
// StreamingIdentifier on a recording with moves, and ModeTracker on sequences of estimates.
// The samples are either raw doubles (NaN, infinities, denormals, non-monotonic and duplicate
// times, constant data) or a damped oscillation with fuzzer-chosen frequency, damping, noise
// and corruptions, so that the confident path is reached too. At most 4096 samples per run.
// Invariants beyond "no crash, no UB, no hang":
//  - every confident estimate has a finite frequency > 0, 0 <= ζ < 1, finite non-negative
//    standard deviations, a finite covariance and a contribution in [0, 1];
//  - a window with a non-finite time or value is rejected with a reason, never confident;
//  - a result without modes says why;
//  - the tracker keeps at most max_modes tracks, each a valid estimate.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <vector>

#include "autoshaper/identification/identify.hpp"
#include "autoshaper/identification/tracker.hpp"
#include "fuzz_input.hpp"

using namespace autoshaper::identification;
using autoshaper::fuzz::FuzzInput;

namespace {

constexpr std::size_t kMaxSamples = 4096;

void check_mode(const ModeEstimate& m) {
  FUZZ_CHECK(std::isfinite(m.frequency_hz) && m.frequency_hz > 0.0);
  FUZZ_CHECK(std::isfinite(m.damping_ratio) && m.damping_ratio >= 0.0 && m.damping_ratio < 1.0);
  FUZZ_CHECK(std::isfinite(m.frequency_std_hz) && m.frequency_std_hz >= 0.0);
  FUZZ_CHECK(std::isfinite(m.damping_ratio_std) && m.damping_ratio_std >= 0.0);
  FUZZ_CHECK(m.covariance.allFinite());
  FUZZ_CHECK(std::isfinite(m.amplitude));
  FUZZ_CHECK(m.contribution >= 0.0 && m.contribution <= 1.0);
}

bool all_finite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// One corruption of a series: a bad value or a bad time at a chosen sample.
void corrupt(FuzzInput& in, std::vector<double>& t, std::vector<double>& v) {
  if (t.empty()) return;
  const std::size_t k = in.u16() % t.size();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  switch (in.u8() % 10) {
    case 0: v[k] = std::numeric_limits<double>::quiet_NaN(); break;
    case 1: v[k] = kInf; break;
    case 2: v[k] = -kInf; break;
    case 3: v[k] = std::numeric_limits<double>::max(); break;
    case 4: v[k] = std::numeric_limits<double>::denorm_min(); break;
    case 5: t[k] = std::numeric_limits<double>::quiet_NaN(); break;
    case 6: if (k > 0) t[k] = t[k - 1]; break;  // duplicate time
    case 7: if (k > 0) std::swap(t[k], t[k - 1]); break;  // time goes back
    case 8: t[k] = kInf; break;
    default: v[k] = in.f64(); break;
  }
}

struct Oscillation {
  double frequency_hz = 10.0;
  double damping = 0.05;
  double amplitude = 1.0;
  double phase = 0.0;
  double noise = 0.0;
  double period_s = 1e-3;
  double quantum = 0.0;  // 0: analog

  static Oscillation from(FuzzInput& in) {
    Oscillation o;
    o.frequency_hz = 0.5 + 100.0 * in.u16() / 65535.0;
    o.damping = 0.6 * in.u8() / 255.0;
    o.amplitude = std::ldexp(1.0 + in.u8(), static_cast<int>(in.u8() % 40) - 20);
    o.phase = 2.0 * std::numbers::pi * in.u8() / 256.0;
    o.noise = o.amplitude * in.u8() / 2550.0;
    o.period_s = std::ldexp(1.0, -static_cast<int>(in.u8() % 14));  // 1 s .. 0.12 ms
    if (in.flag()) o.quantum = o.amplitude / (1.0 + in.u8());
    return o;
  }
  double at(double tau, double n) const {
    const double w = 2.0 * std::numbers::pi * frequency_hz;
    const double wd = w * std::sqrt(std::max(1.0 - damping * damping, 0.0));
    double x = amplitude * std::exp(-damping * w * tau) * std::cos(wd * tau + phase) + noise * n;
    if (quantum > 0.0) x = quantum * std::round(x / quantum);
    return x;
  }
};

IdentificationOptions make_options(FuzzInput& in) {
  IdentificationOptions o;
  o.max_modes = 1 + in.u8() % 3;
  if (in.flag()) o.counts_per_unit = std::ldexp(1.0, static_cast<int>(in.u8() % 30) - 10);
  if (in.flag()) o.segmentation.settle_delay_s = 0.01 * (in.u8() % 10);
  return o;
}

// A window from a synthetic decay, or raw doubles.
FreeDecay make_decay(FuzzInput& in) {
  FreeDecay d;
  const std::size_t n = in.u16() % (kMaxSamples + 1);
  if (in.flag()) {
    d.start_s = in.f64();
    d.rest_position = in.f64();
    for (std::size_t i = 0; i < n && !in.empty(); ++i) {
      d.time_s.push_back(in.f64());
      d.value.push_back(in.f64());
    }
  } else {
    const Oscillation o = Oscillation::from(in);
    d.start_s = static_cast<double>(in.u16());
    for (std::size_t i = 0; i < n; ++i) {
      const double tau = static_cast<double>(i) * o.period_s;
      d.time_s.push_back(d.start_s + tau);
      d.value.push_back(o.at(tau, static_cast<std::int8_t>(in.u8()) / 128.0));
    }
    for (unsigned k = in.u8() % 4; k > 0; --k) corrupt(in, d.time_s, d.value);
  }
  d.end_s = d.time_s.empty() ? d.start_s : d.time_s.back();
  return d;
}

void fuzz_estimate_decay(FuzzInput& in) {
  const IdentificationOptions options = make_options(in);
  const FreeDecay decay = make_decay(in);
  const DecayEstimate e = estimate_decay(decay, options);
  if (e.confident()) {
    FUZZ_CHECK(!e.rejection);
    FUZZ_CHECK(all_finite(decay.time_s) && all_finite(decay.value));
    for (const ModeEstimate& m : e.modes) check_mode(m);
  } else {
    FUZZ_CHECK(e.rejection.has_value());
    FUZZ_CHECK(!e.rejection->detail.empty());
    FUZZ_CHECK(to_string(e.rejection->reason) != "unknown");
  }
}

// A recording of moves, each followed by a decay; or raw doubles for everything.
void fuzz_streaming(FuzzInput& in) {
  const IdentificationOptions options = make_options(in);
  StreamingIdentifier identifier(options);
  std::vector<double> tt, tv, mt, mv;
  if (in.flag()) {
    const std::size_t n = in.u16() % (kMaxSamples + 1);
    for (std::size_t i = 0; i < n && !in.empty(); ++i) {
      tt.push_back(in.f64());
      tv.push_back(in.f64());
      mt.push_back(in.f64());
      mv.push_back(in.f64());
    }
  } else {
    const Oscillation o = Oscillation::from(in);
    const std::size_t moves = 1 + in.u8() % 4;
    const std::size_t hold = 16 + in.u16() % (kMaxSamples / moves - 16 - 8);
    double target = 0.0;
    double t = 0.0;
    for (std::size_t m = 0; m < moves; ++m) {
      const double step = 1.0 + in.u16();
      for (int k = 0; k < 8; ++k) {  // the move: a short ramp
        target += step / 8.0;
        tt.push_back(t), tv.push_back(target), mt.push_back(t), mv.push_back(target);
        t += o.period_s;
      }
      for (std::size_t k = 0; k < hold; ++k) {
        const double tau = static_cast<double>(k) * o.period_s;
        tt.push_back(t), tv.push_back(target), mt.push_back(t);
        mv.push_back(target + o.at(tau, static_cast<std::int8_t>(in.u8()) / 128.0));
        t += o.period_s;
      }
    }
    for (unsigned k = in.u8() % 4; k > 0; --k) corrupt(in, mt, mv);
    for (unsigned k = in.u8() % 2; k > 0; --k) corrupt(in, tt, tv);
  }
  for (std::size_t i = 0; i < tt.size(); ++i) {
    identifier.push_target(tt[i], tv[i]);
    identifier.push_measured(mt[i], mv[i]);
  }
  const IdentificationResult r = identifier.finish();
  FUZZ_CHECK(r.windows_used <= r.windows_seen);
  if (r.confident()) {
    for (const ModeEstimate& m : r.modes) check_mode(m);
    FUZZ_CHECK(r.windows_used > 0);
  } else {
    FUZZ_CHECK(!r.no_confidence_reason.empty());
  }
  for (const RejectedWindow& w : r.windows_rejected) FUZZ_CHECK(!w.detail.empty());
  // Nothing in the data was finite: nothing can be confident.
  if (!all_finite(mv) && std::none_of(mv.begin(), mv.end(), [](double x) { return std::isfinite(x); })) {
    FUZZ_CHECK(!r.confident());
  }
}

// Estimates as the gate lets them through: finite, ω > 0, 0 <= ζ < 1, stds >= 0 (zero too),
// a positive semi-definite covariance (correlation -1..1).
ModeEstimate make_estimate(FuzzInput& in) {
  ModeEstimate m;
  m.frequency_hz = std::ldexp(1.0 + in.u16(), static_cast<int>(in.u8() % 40) - 20);
  m.damping_ratio = in.u16() / 65536.0;
  m.frequency_std_hz = in.flag() ? 0.0 : m.frequency_hz * in.u16() / 65535.0;
  m.damping_ratio_std = in.flag() ? 0.0 : in.u16() / 65535.0;
  m.amplitude = in.u16();
  m.contribution = in.u8() / 255.0;
  if (in.flag()) {
    const double sw = 2.0 * std::numbers::pi * m.frequency_std_hz;
    const double rho = in.u8() / 127.5 - 1.0;
    m.covariance << sw * sw, rho * sw * m.damping_ratio_std, rho * sw * m.damping_ratio_std,
        m.damping_ratio_std * m.damping_ratio_std;
  }
  return m;
}

void fuzz_tracker(FuzzInput& in) {
  TrackerOptions o;
  o.max_modes = 1 + in.u8() % 4;
  o.max_missed_updates = 1 + in.u8() % 12;
  ModeTracker tracker(o);
  for (int update = 0; update < 256 && !in.empty(); ++update) {
    std::vector<ModeEstimate> measured(in.u8() % 5);
    for (auto& m : measured) m = make_estimate(in);
    const auto& tracks = tracker.update(measured);
    FUZZ_CHECK(tracks.size() <= o.max_modes);
    for (const TrackedMode& t : tracks) {
      check_mode(t.estimate);
      FUZZ_CHECK(t.updates >= 1);
      FUZZ_CHECK(t.missed < o.max_missed_updates);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  switch (in.u8() % 3) {
    case 0:
      fuzz_estimate_decay(in);
      break;
    case 1:
      fuzz_streaming(in);
      break;
    default:
      fuzz_tracker(in);
      break;
  }
  return 0;
}
