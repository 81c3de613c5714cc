// The values of autoshaper's flags that are more than a number: the --signal spec of
// identify and the --constraints blocks of design --numeric, and the checks of numeric flags.
// Apart from the subcommands so that a fuzz target (tests/fuzz/fuzz_cli_values.cpp) drives
// them as the command line does.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "autoshaper/can_io/frame.hpp"
#include "autoshaper/shaping/numerical_design.hpp"
#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::cli {

// A flag or value the user got wrong; main prints "autoshaper <command>: <message>" and
// exits with kExitBadInput.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Checks that a flag's value is finite (and in range); the message names the flag.
double require_finite(const std::string& flag, double value);
double require_positive(const std::string& flag, double value);
double require_damping(const std::string& flag, double value);
// A sample period (> 0) shorter than half the period of `mode` (Nyquist), else UsageError.
double require_sampled(const std::string& flag, double period_s, const shaping::Mode& mode);

// Where a signal sits in a CAN frame: COB-ID, byte offset, type, scale.
struct SignalSpec {
  std::uint32_t cob_id = 0;
  std::size_t offset = 0;
  std::string type = "i32";
  double scale = 1.0;
  std::size_t size() const { return type == "i8" || type == "u8" ? 1 : type == "i16" || type == "u16" ? 2 : 4; }
};

// --signal: position, following-error or ID:OFFSET:TYPE[:SCALE] for node `node` (1..127).
// Throws UsageError naming the part that is wrong.
SignalSpec parse_signal(const std::string& text, int node);
// The signal's value in a frame with at least offset + size() data bytes.
double extract(const can_io::CanFrame& f, const SignalSpec& s);

// One --constraints block: zero-derivatives:F,Z,P | zero-vibration-derivatives:F,Z,P |
// insensitivity:F,Z,LO,HI,VTOL[,ZLO,ZHI]. Throws UsageError naming the block.
shaping::ModeConstraint parse_constraint(const std::string& spec);

}  // namespace autoshaper::cli
