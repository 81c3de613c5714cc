// Streaming reader of `time_s,target,measured` CSV recordings (one header line, then one row
// per sample). Lines are read one at a time: a file of any size is read in constant memory.
//
//   CsvReader reader(file);            // reads and checks the header (throws CsvError)
//   StreamingIdentifier id(options);
//   CsvRow row;
//   while (reader.next(row)) {
//     id.push_target(row.time_s, row.target);
//     id.push_measured(row.time_s, row.measured);
//   }
//   IdentificationResult result = id.finish();
//
// Bad lines (wrong field count, a field that is not a number, NaN or infinity, a timestamp
// going backwards) throw CsvError in strict mode; otherwise they are skipped and counted, and
// the first few are kept with their line numbers. Blank lines and lines starting with '#' are
// ignored.
#pragma once

#include <cstddef>
#include <istream>
#include <stdexcept>
#include <string>
#include <vector>

namespace autoshaper::identification {

class CsvError : public std::runtime_error {
 public:
  CsvError(std::size_t line, const std::string& message);
  std::size_t line() const { return line_; }  // 1-based; 0 for the file as a whole

 private:
  std::size_t line_;
};

struct CsvOptions {
  bool strict = false;                  // throw on the first bad line instead of skipping it
  std::size_t max_kept_issues = 20;     // bad lines remembered (all are counted)
  // The longest line read (bytes, without the newline): a longer one is a bad line, its rest
  // skipped without being stored, so /dev/zero or a sparse file cannot grow the memory (an
  // unbounded std::getline held 2 GB). A line with no end within 1 MiB is no CSV: CsvError.
  std::size_t max_line_length = 4096;
  bool is_valid(std::string* error) const;  // max_line_length >= 64
};

struct CsvRow {
  double time_s = 0.0;
  double target = 0.0;
  double measured = 0.0;
  std::size_t line = 0;
};

struct CsvIssue {
  std::size_t line = 0;
  std::string message;
};

class CsvReader {
 public:
  // Reads the header: the columns time_s, target and measured in any order (case-insensitive,
  // other columns ignored). Throws CsvError for an empty input or a bad header.
  explicit CsvReader(std::istream& in, CsvOptions options = {});

  // Next good row; false at the end of the input.
  bool next(CsvRow& row);

  std::size_t rows_read() const { return rows_; }
  std::size_t skipped_lines() const { return skipped_; }
  const std::vector<CsvIssue>& issues() const { return issues_; }  // the first max_kept_issues
  std::size_t line_number() const { return line_; }

 private:
  bool reject(const std::string& message);
  // One line into buffer_ (at most max_line_length bytes); false at the end of the input.
  // Sets too_long_ when the line was longer (its rest is skipped).
  bool read_line();

  std::istream& in_;
  CsvOptions options_;
  std::size_t line_ = 0;
  std::size_t rows_ = 0;
  std::size_t skipped_ = 0;
  std::size_t columns_ = 0;
  std::size_t col_time_ = 0;
  std::size_t col_target_ = 0;
  std::size_t col_measured_ = 0;
  bool have_time_ = false;
  double last_time_ = 0.0;
  std::string buffer_;
  std::vector<char> line_buffer_;
  bool too_long_ = false;
  std::vector<CsvIssue> issues_;
};

}  // namespace autoshaper::identification
