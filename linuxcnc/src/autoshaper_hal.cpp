// autoshaper: the adaptive input shaper as a LinuxCNC 2.9 (uspace) realtime HAL module.
//
//   loadrt autoshaper plugin=/abs/libautoshaper_plugin.so config=/abs/shaper.json
//          [joints=N] [period_ns=1000000] [events=/abs/events.jsonl]   (one line)
//   addf autoshaper.update servo-thread
//
// Threads (plugin.h): create, configure, activate happen here at load (rtapi_app_main), and
// deactivate, destroy at unload; the HAL function `autoshaper.update` only calls process(),
// which is [rt]. status_json, command and take_events are [ctl]: a small non-real-time thread
// started at load polls them every kPollPeriod and hands the values to the cycle through a
// sequence lock; the cycle never waits for it (an inconsistent read keeps the last values).
// The cycle allocates nothing, takes no lock and makes no system call.
//
// Time: the plugin places its shapers on the cycle given to activate(), so the servo period
// must be known at load (`period_ns`, as motmod's servo_period_nsec); the function checks it
// against the period HAL passes on its first call. The cycle clock is CLOCK_MONOTONIC at load
// plus the sum of the periods: the timestamps of process() and of the feedback are one clock.
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <dlfcn.h>
#include <time.h>

#include <nlohmann/json.hpp>

#include "autoshaper/plugin.h"
// clang-format off
#include "rtapi.h"
#include "rtapi_app.h"
#include "hal.h"
// clang-format on

// ---- module parameters (rtapi_app sets them before rtapi_app_main) ----
// Globals with C names: rtapi_app finds them through the rtapi_info_* symbols.
static char* plugin = nullptr;
RTAPI_MP_STRING(plugin, "absolute path of libautoshaper_plugin.so")
static char* config = nullptr;
RTAPI_MP_STRING(config, "path of the plugin's JSON configuration (docs/plugin.md)")
static int joints = 0;
RTAPI_MP_INT(joints, "joints to shape, 1..16 (default: the configuration's axes)")
static int period_ns = 1000000;
RTAPI_MP_INT(period_ns, "period of the thread autoshaper.update runs in, ns (default 1 ms)")
static char* events = nullptr;
RTAPI_MP_STRING(events, "file the plugin's events are appended to, JSON lines (default: none)")
static int monotonic = 0;
RTAPI_MP_INT(monotonic,
             "1: the cycle's time is CLOCK_MONOTONIC read each cycle, the feedback's "
             "N.feedback-time-s when set; 0 (default): load time plus the periods")
MODULE_DESCRIPTION("autoshaper adaptive input shaper");

namespace {

constexpr const char* kName = "autoshaper";
constexpr int kMaxJoints = 16;  // EMCMOT_MAX_JOINTS
constexpr auto kPollPeriod = std::chrono::milliseconds(20);

// autoshaper.N.tuning-state
enum TuningState : int32_t {
  kInactive = 0,   // no status yet, or the plugin is not active
  kFixed = 1,      // mode fixed: the shaper is never changed
  kRecommend = 2,  // mode recommend: identifies, reports, never swaps
  kTracking = 3,   // mode auto, the shaper in use is the one wanted
  kFrozen = 4,     // mode auto, frozen (FREEZE on)
  kPending = 5,    // mode auto, a new shaper published, waiting for rest or fading in
  kVerifying = 6   // mode auto, a new shaper in use, not yet verified good
};

// What the status poller hands to the cycle for one joint.
struct StatusValues {
  double frequency_hz = 0.0;
  double frequency_std_hz = 0.0;
  double damping_ratio = 0.0;
  double damping_ratio_std = 0.0;
  double shaper_duration_s = 0.0;
  double residual_vibration = 0.0;
  int32_t tuning_state = kInactive;
  int32_t shaper_id = 0;
  uint32_t moves = 0;
};

// One writer (the poller), one reader (the cycle), never blocking the reader: the reader
// copies only when no write was in progress or happened meanwhile (Boehm's seqlock; fields
// are relaxed atomics so that the concurrent access is defined).
class StatusBox {
 public:
  void write(const StatusValues& v) {
    const uint32_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    frequency_hz_.store(v.frequency_hz, std::memory_order_relaxed);
    frequency_std_hz_.store(v.frequency_std_hz, std::memory_order_relaxed);
    damping_ratio_.store(v.damping_ratio, std::memory_order_relaxed);
    damping_ratio_std_.store(v.damping_ratio_std, std::memory_order_relaxed);
    shaper_duration_s_.store(v.shaper_duration_s, std::memory_order_relaxed);
    residual_vibration_.store(v.residual_vibration, std::memory_order_relaxed);
    tuning_state_.store(v.tuning_state, std::memory_order_relaxed);
    shaper_id_.store(v.shaper_id, std::memory_order_relaxed);
    moves_.store(v.moves, std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }
  // True and *out set when a consistent snapshot newer than *seen was read.
  bool try_read(uint32_t* seen, StatusValues* out) const noexcept {
    const uint32_t s1 = seq_.load(std::memory_order_acquire);
    if ((s1 & 1u) != 0 || s1 == *seen) return false;
    StatusValues v;
    v.frequency_hz = frequency_hz_.load(std::memory_order_relaxed);
    v.frequency_std_hz = frequency_std_hz_.load(std::memory_order_relaxed);
    v.damping_ratio = damping_ratio_.load(std::memory_order_relaxed);
    v.damping_ratio_std = damping_ratio_std_.load(std::memory_order_relaxed);
    v.shaper_duration_s = shaper_duration_s_.load(std::memory_order_relaxed);
    v.residual_vibration = residual_vibration_.load(std::memory_order_relaxed);
    v.tuning_state = tuning_state_.load(std::memory_order_relaxed);
    v.shaper_id = shaper_id_.load(std::memory_order_relaxed);
    v.moves = moves_.load(std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    if (seq_.load(std::memory_order_relaxed) != s1) return false;
    *seen = s1;
    *out = v;
    return true;
  }

 private:
  std::atomic<uint32_t> seq_{0};
  std::atomic<double> frequency_hz_{0}, frequency_std_hz_{0}, damping_ratio_{0},
      damping_ratio_std_{0}, shaper_duration_s_{0}, residual_vibration_{0};
  std::atomic<int32_t> tuning_state_{kInactive}, shaper_id_{0};
  std::atomic<uint32_t> moves_{0};
};
static_assert(std::atomic<double>::is_always_lock_free, "the cycle must not lock");

// The joint's pins; in HAL shared memory (hal_malloc).
struct JointPins {
  hal_float_t* target;
  hal_float_t* feedback;
  hal_float_t* shaped;
  hal_bit_t* bypass;
  hal_float_t* bypass_mix;  // out: 0 the shaped target, 1 the target, between: fading
  // status (out)
  hal_float_t* frequency_hz;
  hal_float_t* frequency_std_hz;
  hal_float_t* damping_ratio;
  hal_float_t* damping_ratio_std;
  hal_float_t* shaper_duration_s;
  hal_float_t* residual_vibration;
  hal_s32_t* tuning_state;
  hal_s32_t* shaper_id;
  hal_u32_t* moves;
  hal_u32_t* process_errors;
  // in: CLOCK_MONOTONIC time (s) the feedback was sampled at, e.g. its SYNC's; 0: unknown.
  // The same as the previous cycle's: no new sample. With monotonic=1 also its timestamp.
  hal_float_t* feedback_time_s;
  // in: cycles between the feedback's sampling and this cycle (-1: unknown, this cycle's
  // time); with the cycle clock (monotonic=0) its time is that many periods back.
  hal_s32_t* feedback_age;
  // commands (in): a rising edge of a bit sends the command; mode and freeze act on change
  hal_bit_t* reidentify;
  hal_bit_t* roll_back;
  hal_bit_t* reset;
  hal_bit_t* freeze;
  hal_s32_t* mode;  // 0 auto, 1 recommend, 2 fixed
};

struct GlobalPins {
  hal_float_t* bypass_fade_s;  // in: time a bypass toggle fades over (0: switch at once)
  hal_bit_t* period_error;     // out: the thread's period is not period_ns: output = target
};

// Per joint state of the cycle (process memory; only the cycle writes it, except the
// atomics, which the poller reads).
struct JointRt {
  double last_shaped = 0.0;
  double output = 0.0;
  double bypass_mix = 0.0;  // 0: shaped, 1: target
  bool have_output = false;
  bool last_reidentify = false, last_roll_back = false, last_reset = false;
  std::atomic<uint32_t> reidentify_edges{0}, roll_back_edges{0}, reset_edges{0};
  std::atomic<bool> freeze{false};
  std::atomic<int32_t> mode{-1};
  uint32_t status_seen = 0;
  int64_t last_feedback_time_ns = 0;
  StatusBox status;
};

struct Module {
  int comp_id = -1;
  void* library = nullptr;
  const autoshaper_plugin_api* api = nullptr;
  autoshaper_instance* instance = nullptr;
  bool active = false;
  int joint_count = 0;
  JointPins* pins = nullptr;
  GlobalPins* global = nullptr;
  std::unique_ptr<JointRt[]> rt;
  int64_t now_ns = 0;
  bool first_cycle = true;
  bool period_ok = true;
  std::atomic<long> period_seen_ns{0};  // the period of the first call, for the poller's message
  // the poller
  std::thread poller;
  std::mutex stop_mutex;
  std::condition_variable stop_cv;
  bool stop = false;
  std::FILE* events_file = nullptr;
};

Module* g_module = nullptr;

bool rising(bool now, bool* last) {
  const bool edge = now && !*last;
  *last = now;
  return edge;
}

// ---- the cycle ----
void update(void* arg, long period) {
  Module& m = *static_cast<Module*>(arg);
  if (m.first_cycle) {
    m.first_cycle = false;
    m.period_ok = period == period_ns;
    m.period_seen_ns.store(period, std::memory_order_relaxed);
  }
  if (monotonic) {
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);  // vDSO: no system call
    m.now_ns = std::max(m.now_ns + 1, static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec);
  } else {
    m.now_ns += period;
  }
  *m.global->period_error = !m.period_ok;
  const double fade_s = *m.global->bypass_fade_s;
  const double fade_step = fade_s > 0.0 ? static_cast<double>(period) * 1e-9 / fade_s : 1.0;

  for (int i = 0; i < m.joint_count; ++i) {
    JointPins& p = m.pins[i];
    JointRt& j = m.rt[i];
    const double target = *p.target;
    double shaped = j.last_shaped;
    if (m.period_ok) {
      // With the real clock, a feedback stamped with its SYNC's time: a late cycle or TPDO
      // does not misplace it; one stamped as the previous cycle's is no new sample.
      int64_t time_ns = m.now_ns;
      uint32_t flags = AUTOSHAPER_MEASUREMENT_FRESH;
      // (Beyond 9e9 s, year 2255, or not a number: not a time; llround would overflow.)
      if (*p.feedback_time_s > 0.0 && *p.feedback_time_s < 9.0e9) {
        const auto sampled_ns = static_cast<int64_t>(std::llround(*p.feedback_time_s * 1e9));
        if (sampled_ns == j.last_feedback_time_ns) flags = 0;  // no TPDO came: no new sample
        j.last_feedback_time_ns = sampled_ns;
        if (monotonic) time_ns = std::min(m.now_ns, sampled_ns);
      }
      if (!monotonic && *p.feedback_age > 0) time_ns = m.now_ns - int64_t{*p.feedback_age} * period;
      const autoshaper_measurement measurement{*p.feedback, time_ns, flags, 0};
      const int rc = m.api->process(m.instance, static_cast<uint32_t>(i), m.now_ns, target,
                                    &measurement, &shaped);
      // A bad target before the first good one leaves shaped unwritten (nothing to hold).
      if (rc != AUTOSHAPER_OK) *p.process_errors = *p.process_errors + 1;
      if (rc == AUTOSHAPER_OK) j.have_output = true;
    } else {
      shaped = target;  // cannot shape on an unknown cycle: pass through, say so on the pin
      j.have_output = std::isfinite(target);
    }
    j.last_shaped = shaped;

    // Bypass: the plugin has no identity command, so the cycle fades between its output and
    // the target: y = s + a·(t − s), a moving by T/fade_s per cycle. At rest s = t and the
    // toggle is invisible; in a move the extra step per cycle is at most |t − s|·T/fade_s.
    const double goal = *p.bypass ? 1.0 : 0.0;
    if (j.bypass_mix < goal) j.bypass_mix = std::min(goal, j.bypass_mix + fade_step);
    if (j.bypass_mix > goal) j.bypass_mix = std::max(goal, j.bypass_mix - fade_step);
    double y = shaped;
    if (j.bypass_mix >= 1.0) {
      y = target;
    } else if (j.bypass_mix > 0.0) {
      y = shaped + j.bypass_mix * (target - shaped);
    }
    if (std::isfinite(y) && j.have_output) j.output = y;  // a NaN target holds the last output
    *p.shaped = j.output;
    *p.bypass_mix = j.bypass_mix;

    StatusValues s;
    if (j.status.try_read(&j.status_seen, &s)) {
      *p.frequency_hz = s.frequency_hz;
      *p.frequency_std_hz = s.frequency_std_hz;
      *p.damping_ratio = s.damping_ratio;
      *p.damping_ratio_std = s.damping_ratio_std;
      *p.shaper_duration_s = s.shaper_duration_s;
      *p.residual_vibration = s.residual_vibration;
      *p.tuning_state = s.tuning_state;
      *p.shaper_id = s.shaper_id;
      *p.moves = s.moves;
    }
    if (rising(*p.reidentify, &j.last_reidentify))
      j.reidentify_edges.fetch_add(1, std::memory_order_relaxed);
    if (rising(*p.roll_back, &j.last_roll_back))
      j.roll_back_edges.fetch_add(1, std::memory_order_relaxed);
    if (rising(*p.reset, &j.last_reset)) j.reset_edges.fetch_add(1, std::memory_order_relaxed);
    j.freeze.store(*p.freeze, std::memory_order_relaxed);
    j.mode.store(*p.mode, std::memory_order_relaxed);
  }
}

// ---- the poller (non-real-time) ----
double number_or(const nlohmann::json& j, const char* key, double fallback) {
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : fallback;
}

StatusValues values_of(const nlohmann::json& axis, bool active) {
  StatusValues v;
  const auto& est = axis.value("estimate", nlohmann::json::array());
  const nlohmann::json* dominant = nullptr;
  for (const auto& e : est)
    if (!dominant || number_or(e, "contribution", 0) > number_or(*dominant, "contribution", 0))
      dominant = &e;
  if (dominant) {
    v.frequency_hz = number_or(*dominant, "frequency_hz", 0);
    v.frequency_std_hz = number_or(*dominant, "frequency_std_hz", 0);
    v.damping_ratio = number_or(*dominant, "damping_ratio", 0);
    v.damping_ratio_std = number_or(*dominant, "damping_ratio_std", 0);
  }
  if (const auto it = axis.find("shaper"); it != axis.end() && it->is_object()) {
    v.shaper_duration_s = number_or(*it, "duration_s", 0);
    v.shaper_id = static_cast<int32_t>(number_or(*it, "id", 0));
  }
  if (const auto it = axis.find("last_move"); it != axis.end() && it->is_object())
    v.residual_vibration = number_or(*it, "residual_vibration", 0);
  v.moves = static_cast<uint32_t>(number_or(axis, "moves", 0));
  const std::string mode = axis.value("mode", "");
  const auto is_set = [&](const char* key) {
    const auto it = axis.find(key);
    return it != axis.end() && !it->is_null();
  };
  if (!active)
    v.tuning_state = kInactive;
  else if (mode == "fixed")
    v.tuning_state = kFixed;
  else if (mode == "recommend")
    v.tuning_state = kRecommend;
  else if (axis.value("frozen", false))
    v.tuning_state = kFrozen;
  else if (is_set("pending_shaper_id"))
    v.tuning_state = kPending;
  else if (is_set("verifying_shaper_id"))
    v.tuning_state = kVerifying;
  else
    v.tuning_state = kTracking;
  return v;
}

void send_command(Module& m, int joint, int command, const char* argument) {
  char error[256] = "";
  const int rc = m.api->command(m.instance, static_cast<uint32_t>(joint), command, argument, error,
                                sizeof error);
  if (rc != AUTOSHAPER_OK)
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: joint %d: command %d%s%s refused (%d): %s\n", kName, joint,
                    command, argument ? " " : "", argument ? argument : "", rc, error);
}

void poll_once(Module& m, std::vector<char>& buffer, std::vector<uint32_t>& edges,
               std::vector<int>& freeze, std::vector<int32_t>& mode, bool* period_reported) {
  if (!m.period_ok && !*period_reported) {
    *period_reported = true;
    rtapi_print_msg(RTAPI_MSG_ERR,
                    "%s: autoshaper.update runs in a thread of %ld ns, but period_ns=%d: not "
                    "shaping (shaped = target, pin autoshaper.period-error); load with "
                    "period_ns=%ld\n",
                    kName, m.period_seen_ns.load(), period_ns, m.period_seen_ns.load());
  }
  static const char* const kModes[] = {"auto", "recommend", "fixed"};
  for (int i = 0; i < m.joint_count; ++i) {
    JointRt& j = m.rt[i];
    const uint32_t counts[3] = {j.reidentify_edges.load(), j.roll_back_edges.load(),
                                j.reset_edges.load()};
    const int commands[3] = {AUTOSHAPER_COMMAND_REIDENTIFY, AUTOSHAPER_COMMAND_ROLL_BACK,
                             AUTOSHAPER_COMMAND_RESET};
    for (int c = 0; c < 3; ++c) {
      uint32_t& seen = edges[static_cast<std::size_t>(i * 3 + c)];
      if (counts[c] != seen) {
        seen = counts[c];
        send_command(m, i, commands[c], nullptr);
      }
    }
    const int f = j.freeze.load() ? 1 : 0;
    if (f != freeze[static_cast<std::size_t>(i)]) {
      freeze[static_cast<std::size_t>(i)] = f;
      send_command(m, i, AUTOSHAPER_COMMAND_FREEZE, f ? "on" : "off");
    }
    const int32_t md = j.mode.load();
    if (md != mode[static_cast<std::size_t>(i)] && md >= 0) {
      mode[static_cast<std::size_t>(i)] = md;
      if (md <= 2)
        send_command(m, i, AUTOSHAPER_COMMAND_SET_MODE, kModes[md]);
      else
        rtapi_print_msg(RTAPI_MSG_ERR,
                        "%s: joint %d: mode %d unknown (0 auto, 1 recommend, 2 fixed)\n", kName, i,
                        md);
    }
  }

  std::size_t needed = 0;
  int rc = m.api->status_json(m.instance, buffer.data(), buffer.size(), &needed);
  if (rc == AUTOSHAPER_BUFFER_TOO_SMALL) {
    buffer.resize(needed + 4096);
    rc = m.api->status_json(m.instance, buffer.data(), buffer.size(), &needed);
  }
  if (rc == AUTOSHAPER_OK) {
    const auto status = nlohmann::json::parse(buffer.data(), nullptr, false);
    if (!status.is_discarded()) {
      const bool active = status.value("active", false);
      const auto& axes = status.value("axes", nlohmann::json::array());
      for (int i = 0; i < m.joint_count && static_cast<std::size_t>(i) < axes.size(); ++i)
        m.rt[i].status.write(values_of(axes[static_cast<std::size_t>(i)], active));
    }
  }

  if (m.events_file) {
    std::size_t written = 0;
    for (;;) {
      rc = m.api->take_events(m.instance, buffer.data(), buffer.size(), &written);
      if (rc == AUTOSHAPER_BUFFER_TOO_SMALL) {
        buffer.resize(buffer.size() * 2);
        continue;
      }
      if (rc != AUTOSHAPER_OK || written == 0) break;
      std::fwrite(buffer.data(), 1, written, m.events_file);
    }
    std::fflush(m.events_file);
  }
}

void poll(Module& m) {
  std::vector<char> buffer(64 * 1024);
  std::vector<uint32_t> edges(static_cast<std::size_t>(m.joint_count) * 3, 0);
  std::vector<int> freeze(static_cast<std::size_t>(m.joint_count), 0);
  std::vector<int32_t> mode(static_cast<std::size_t>(m.joint_count), -1);
  for (int i = 0; i < m.joint_count; ++i) mode[static_cast<std::size_t>(i)] = *m.pins[i].mode;
  bool period_reported = false;
  std::unique_lock lock(m.stop_mutex);
  while (!m.stop) {
    lock.unlock();
    poll_once(m, buffer, edges, freeze, mode, &period_reported);
    lock.lock();
    m.stop_cv.wait_for(lock, kPollPeriod, [&] { return m.stop; });
  }
  lock.unlock();
  poll_once(m, buffer, edges, freeze, mode, &period_reported);  // the last events
}

// ---- load and unload ----
bool read_file(const char* path, std::string* text) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream s;
  s << in.rdbuf();
  *text = s.str();
  return static_cast<bool>(in) || in.eof();
}

int make_pins(Module& m) {
  const int id = m.comp_id;
  m.global = static_cast<GlobalPins*>(hal_malloc(sizeof(GlobalPins)));
  m.pins = static_cast<JointPins*>(
      hal_malloc(sizeof(JointPins) * static_cast<std::size_t>(m.joint_count)));
  if (!m.global || !m.pins) return -ENOMEM;
  int r = 0;
  r |= hal_pin_float_newf(HAL_IN, &m.global->bypass_fade_s, id, "%s.bypass-fade-s", kName);
  r |= hal_pin_bit_newf(HAL_OUT, &m.global->period_error, id, "%s.period-error", kName);
  if (r) return r;
  *m.global->bypass_fade_s = 0.1;
  *m.global->period_error = false;
  for (int n = 0; n < m.joint_count; ++n) {
    JointPins& p = m.pins[n];
    r |= hal_pin_float_newf(HAL_IN, &p.target, id, "%s.%d.target", kName, n);
    r |= hal_pin_float_newf(HAL_IN, &p.feedback, id, "%s.%d.feedback", kName, n);
    r |= hal_pin_float_newf(HAL_IN, &p.feedback_time_s, id, "%s.%d.feedback-time-s", kName, n);
    r |= hal_pin_s32_newf(HAL_IN, &p.feedback_age, id, "%s.%d.feedback-age", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.shaped, id, "%s.%d.shaped", kName, n);
    r |= hal_pin_bit_newf(HAL_IN, &p.bypass, id, "%s.%d.bypass", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.bypass_mix, id, "%s.%d.bypass-mix", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.frequency_hz, id, "%s.%d.frequency-hz", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.frequency_std_hz, id, "%s.%d.frequency-std-hz", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.damping_ratio, id, "%s.%d.damping-ratio", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.damping_ratio_std, id, "%s.%d.damping-ratio-std", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.shaper_duration_s, id, "%s.%d.shaper-duration-s", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.residual_vibration, id, "%s.%d.residual-vibration", kName,
                            n);
    r |= hal_pin_s32_newf(HAL_OUT, &p.tuning_state, id, "%s.%d.tuning-state", kName, n);
    r |= hal_pin_s32_newf(HAL_OUT, &p.shaper_id, id, "%s.%d.shaper-id", kName, n);
    r |= hal_pin_u32_newf(HAL_OUT, &p.moves, id, "%s.%d.moves", kName, n);
    r |= hal_pin_u32_newf(HAL_OUT, &p.process_errors, id, "%s.%d.process-errors", kName, n);
    r |= hal_pin_bit_newf(HAL_IN, &p.reidentify, id, "%s.%d.reidentify", kName, n);
    r |= hal_pin_bit_newf(HAL_IN, &p.roll_back, id, "%s.%d.roll-back", kName, n);
    r |= hal_pin_bit_newf(HAL_IN, &p.reset, id, "%s.%d.reset", kName, n);
    r |= hal_pin_bit_newf(HAL_IN, &p.freeze, id, "%s.%d.freeze", kName, n);
    r |= hal_pin_s32_newf(HAL_IN, &p.mode, id, "%s.%d.mode", kName, n);
    if (r) return r;
    *p.shaped = 0.0;
    *p.feedback_time_s = 0.0;
    *p.feedback_age = -1;
    *p.mode = -1;  // -1: as configured; set 0 auto, 1 recommend, 2 fixed
    *p.process_errors = 0;
  }
  return 0;
}

void stop_poller(Module& m) {
  if (m.poller.joinable()) {
    {
      std::lock_guard lock(m.stop_mutex);
      m.stop = true;
    }
    m.stop_cv.notify_all();
    m.poller.join();
  }
}

// After hal_exit, when no thread calls autoshaper.update any more.
void release_plugin(Module& m) {
  if (m.active) m.api->deactivate(m.instance);
  if (m.instance) m.api->destroy(m.instance);
  if (m.events_file) std::fclose(m.events_file);
  if (m.library) dlclose(m.library);
  m.active = false;
  m.instance = nullptr;
  m.events_file = nullptr;
  m.library = nullptr;
}

// Everything of rtapi_app_main but hal_init/hal_exit; a message names what was wrong.
int load(Module& m) {
  if (!plugin || plugin[0] != '/') {
    rtapi_print_msg(RTAPI_MSG_ERR,
                    "%s: plugin= must be the absolute path of libautoshaper_plugin.so (got %s)\n",
                    kName, plugin ? plugin : "nothing");
    return -EINVAL;
  }
  if (!config || !config[0]) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: config= (the plugin's JSON configuration) is required\n",
                    kName);
    return -EINVAL;
  }
  if (period_ns < 10000 || period_ns > 1000000000) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: period_ns=%d out of range [10000, 1e9]\n", kName,
                    period_ns);
    return -EINVAL;
  }
  std::string json;
  if (!read_file(config, &json)) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: config=%s: cannot read: %s\n", kName, config,
                    std::strerror(errno));
    return -EINVAL;
  }
  m.library = dlopen(plugin, RTLD_NOW | RTLD_LOCAL);
  if (!m.library) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: plugin=%s: %s\n", kName, plugin, dlerror());
    return -EINVAL;
  }
  const auto entry = reinterpret_cast<autoshaper_plugin_entry_fn>(
      dlsym(m.library, AUTOSHAPER_PLUGIN_ENTRY_SYMBOL));
  if (!entry) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: plugin=%s: no symbol %s\n", kName, plugin,
                    AUTOSHAPER_PLUGIN_ENTRY_SYMBOL);
    return -EINVAL;
  }
  m.api = entry(AUTOSHAPER_ABI_MAJOR);
  if (!m.api) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: plugin=%s: does not speak ABI %u\n", kName, plugin,
                    AUTOSHAPER_ABI_MAJOR);
    return -EINVAL;
  }
  char error[1024] = "";
  m.instance = m.api->create(json.c_str(), error, sizeof error);
  if (!m.instance) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: config=%s: %s\n", kName, config, error);
    return -EINVAL;
  }
  const int axes = static_cast<int>(m.api->axis_count(m.instance));
  m.joint_count = joints > 0 ? joints : axes;
  if (joints < 0 || m.joint_count > axes || m.joint_count > kMaxJoints) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: joints=%d: must be 1..%d (config=%s has %d axes)\n", kName,
                    joints, std::min(axes, kMaxJoints), config, axes);
    return -EINVAL;
  }
  if (events && events[0]) {
    m.events_file = std::fopen(events, "a");
    if (!m.events_file) {
      rtapi_print_msg(RTAPI_MSG_ERR, "%s: events=%s: cannot open: %s\n", kName, events,
                      std::strerror(errno));
      return -EINVAL;
    }
  }
  if (const int r = make_pins(m); r != 0) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: cannot create the pins (%d)\n", kName, r);
    return r;
  }
  m.rt = std::make_unique<JointRt[]>(static_cast<std::size_t>(m.joint_count));
  if (m.api->activate(m.instance, period_ns * 1e-9, error, sizeof error) != AUTOSHAPER_OK) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: config=%s: activate at period_ns=%d: %s\n", kName, config,
                    period_ns, error);
    return -EINVAL;
  }
  m.active = true;
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  m.now_ns = static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
  const int r = hal_export_funct("autoshaper.update", update, &m, 1, 0, m.comp_id);
  if (r != 0) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: cannot export autoshaper.update (%d)\n", kName, r);
    return r;
  }
  m.poller = std::thread(poll, std::ref(m));
  rtapi_print_msg(RTAPI_MSG_INFO, "%s: %s %s, %d joint(s), period %d ns, config %s\n", kName,
                  m.api->name, m.api->version, m.joint_count, period_ns, config);
  return 0;
}

}  // namespace

extern "C" int rtapi_app_main(void) {
  auto m = std::make_unique<Module>();
  m->comp_id = hal_init(kName);
  if (m->comp_id < 0) return m->comp_id;
  int r = -EINVAL;
  try {
    r = load(*m);
  } catch (const std::exception& e) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: %s\n", kName, e.what());
    r = -EINVAL;
  }
  if (r != 0) {
    stop_poller(*m);
    hal_exit(m->comp_id);
    release_plugin(*m);
    return r;
  }
  hal_ready(m->comp_id);
  g_module = m.release();
  return 0;
}

extern "C" void rtapi_app_exit(void) {
  if (!g_module) return;
  // The poller first (it reads pins), then hal_exit (the function leaves its thread), then
  // the plugin: process() must not run on a deactivated or destroyed instance.
  stop_poller(*g_module);
  hal_exit(g_module->comp_id);
  release_plugin(*g_module);
  delete g_module;
  g_module = nullptr;
}
