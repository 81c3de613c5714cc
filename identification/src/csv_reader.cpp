#include "autoshaper/identification/csv_reader.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstring>
#include <stdexcept>
#include <cmath>
#include <fmt/format.h>
#include <string_view>

namespace autoshaper::identification {

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    fields.push_back(trim(line.substr(start, comma == std::string_view::npos ? line.npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool skippable(std::string_view line) {
  const std::string_view t = trim(line);
  return t.empty() || t.front() == '#';
}

}  // namespace

CsvError::CsvError(std::size_t line, const std::string& message)
    : std::runtime_error(line > 0 ? fmt::format("line {}: {}", line, message) : message),
      line_(line) {}

bool CsvOptions::is_valid(std::string* error) const {
  if (max_line_length < 64) {
    if (error) *error = fmt::format("CSV reader options: max_line_length must be >= 64, got {}", max_line_length);
    return false;
  }
  return true;
}

namespace {
const CsvOptions& validated(const CsvOptions& options) {
  std::string error;
  if (!options.is_valid(&error)) throw std::invalid_argument(error);
  return options;
}
constexpr std::streamsize kMaxSkippedLine = 1 << 20;
}  // namespace

bool CsvReader::read_line() {
  too_long_ = false;
  buffer_.clear();
  if (in_.bad() || in_.eof() || (in_.fail() && !in_.eof())) return false;
  in_.getline(line_buffer_.data(), static_cast<std::streamsize>(line_buffer_.size()));
  const auto got = static_cast<std::size_t>(in_.gcount());
  if (in_.bad()) return false;
  std::size_t length = got;
  if (in_.fail()) {
    if (got == 0 && in_.eof()) return false;  // nothing left
    if (!in_.eof()) {
      // The line did not fit: skip its rest, at most kMaxSkippedLine bytes of it.
      too_long_ = true;
      in_.clear();
      in_.ignore(kMaxSkippedLine, '\n');
      if (in_.gcount() == kMaxSkippedLine && !in_.eof()) {
        throw CsvError(line_ + 1, fmt::format("no end of line within {} bytes: not a CSV "
                                              "recording", kMaxSkippedLine));
      }
      if (in_.eof()) in_.clear(std::ios::eofbit);
    } else {
      in_.clear(std::ios::eofbit);  // a last line without a newline
    }
  } else if (got > 0) {
    length = got - 1;  // the newline was extracted and counted
  }
  buffer_.assign(line_buffer_.data(), std::min(length, options_.max_line_length));
  return true;
}

CsvReader::CsvReader(std::istream& in, CsvOptions options)
    : in_(in), options_(validated(options)), line_buffer_(options_.max_line_length + 1) {
  buffer_.reserve(options_.max_line_length);
  while (read_line()) {
    ++line_;
    if (too_long_) {
      throw CsvError(line_, fmt::format("the header is longer than {} bytes (expected "
                                        "'time_s,target,measured')", options_.max_line_length));
    }
    if (!buffer_.empty() && buffer_.back() == '\r') buffer_.pop_back();
    if (line_ == 1 && buffer_.size() >= 3 && buffer_.compare(0, 3, "\xEF\xBB\xBF") == 0)
      buffer_.erase(0, 3);  // UTF-8 byte order mark
    if (skippable(buffer_)) continue;
    const auto fields = split(buffer_);
    bool t = false, g = false, m = false;
    for (std::size_t i = 0; i < fields.size(); ++i) {
      const std::string name = lower(fields[i]);
      if (name == "time_s") { col_time_ = i; t = true; }
      else if (name == "target") { col_target_ = i; g = true; }
      else if (name == "measured") { col_measured_ = i; m = true; }
    }
    if (!t || !g || !m) {
      throw CsvError(line_, fmt::format("the header must name the columns time_s, target and "
                                        "measured; got '{}'",
                                        buffer_));
    }
    columns_ = fields.size();
    return;
  }
  throw CsvError(0, "empty input: no header line (expected 'time_s,target,measured')");
}

bool CsvReader::reject(const std::string& message) {
  if (options_.strict) throw CsvError(line_, message);
  ++skipped_;
  if (issues_.size() < options_.max_kept_issues) issues_.push_back(CsvIssue{line_, message});
  return false;
}

bool CsvReader::next(CsvRow& row) {
  while (read_line()) {
    ++line_;
    if (too_long_) {
      reject(fmt::format("longer than {} bytes", options_.max_line_length));
      continue;
    }
    if (!buffer_.empty() && buffer_.back() == '\r') buffer_.pop_back();
    if (skippable(buffer_)) continue;
    const auto fields = split(buffer_);
    if (fields.size() != columns_) {
      reject(fmt::format("{} fields, the header has {}", fields.size(), columns_));
      continue;
    }
    double v[3];
    const std::size_t cols[3] = {col_time_, col_target_, col_measured_};
    const char* names[3] = {"time_s", "target", "measured"};
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      const std::string_view f = fields[cols[k]];
      const char* end = f.data() + f.size();
      const auto [ptr, ec] = std::from_chars(f.data(), end, v[k]);
      if (f.empty() || ec != std::errc() || ptr != end) {
        ok = reject(fmt::format("{} '{}' is not a number", names[k], f));
        break;
      }
      if (!std::isfinite(v[k])) ok = reject(fmt::format("{} is {} (not finite)", names[k], f));
    }
    if (!ok) continue;
    if (have_time_ && v[0] < last_time_) {
      reject(fmt::format("time goes backwards: {} s after {} s", v[0], last_time_));
      continue;
    }
    have_time_ = true;
    last_time_ = v[0];
    row = CsvRow{v[0], v[1], v[2], line_};
    ++rows_;
    return true;
  }
  return false;
}

}  // namespace autoshaper::identification
