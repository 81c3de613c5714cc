#include "autoshaper/can_io/eds.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <fstream>
#include <sstream>

namespace autoshaper::can_io {
namespace {

struct Value {
  std::string text;
  int line = 0;
};
struct Section {
  std::string name;  // as written
  int line = 0;
  std::map<std::string, Value> keys;  // lower-case key
};

std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}

std::string upper(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return r;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

// "0x1A", "26": CiA 306 numbers (hex with 0x, else decimal).
std::optional<std::uint64_t> number(std::string_view s) {
  s = trim(s);
  int base = 10;
  if (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
    s.remove_prefix(2);
    base = 16;
  }
  if (s.empty()) return std::nullopt;
  std::uint64_t v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v, base);
  if (r.ec != std::errc{} || r.ptr != s.data() + s.size()) return std::nullopt;
  return v;
}

bool hex_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    return std::isxdigit(static_cast<unsigned char>(c)) != 0;
  });
}

class Parser {
 public:
  Parser(std::string_view text, const std::string& name) : name_(name) { split(text); }

  EdsFile build() {
    EdsFile f;
    f.name = name_;
    if (const Section* d = section("DEVICEINFO")) {
      f.device.vendor_name = text(*d, "vendorname");
      f.device.product_name = text(*d, "productname");
      f.device.vendor_number = optional_number(*d, "vendornumber", 0xFFFFFFFFu);
      f.device.product_number = optional_number(*d, "productnumber", 0xFFFFFFFFu);
      f.device.revision_number = optional_number(*d, "revisionnumber", 0xFFFFFFFFu);
    }
    f.dcf = section("DEVICECOMISSIONING") != nullptr;
    for (const auto& [key, s] : sections_) {
      if (key.size() != 4 || !hex_digits(key)) continue;
      EdsObject o = object(s);
      f.objects.emplace(o.index, std::move(o));
    }
    for (const auto& [_, o] : f.objects)
      for (const auto& [__, e] : o.entries)
        if (e.parameter_value) f.dcf = true;
    // Every object the lists name must be described.
    for (const char* list : {"MANDATORYOBJECTS", "OPTIONALOBJECTS", "MANUFACTUREROBJECTS"}) {
      const Section* s = section(list);
      if (!s) continue;
      const auto count = required_number(*s, "supportedobjects", 0xFFFF);
      for (std::uint64_t k = 1; k <= count; ++k) {
        const std::string key = std::to_string(k);
        const auto idx = required_number(*s, key, 0xFFFF);
        if (!f.objects.count(static_cast<std::uint16_t>(idx)))
          error(s->keys.at(key).line,
                fmt::format("[{}] {}=0x{:04X}: no section [{:04X}] describes it", s->name, key, idx,
                            idx));
      }
    }
    return f;
  }

 private:
  void split(std::string_view text) {
    Section* current = nullptr;
    int line_no = 0;
    while (!text.empty()) {
      const std::size_t end = text.find('\n');
      std::string_view line = text.substr(0, end);
      text = end == std::string_view::npos ? std::string_view{} : text.substr(end + 1);
      ++line_no;
      line = trim(line);
      if (line.empty() || line[0] == ';' || line[0] == '#') continue;
      if (line[0] == '[') {
        if (line.back() != ']') error(line_no, fmt::format("section header '{}' lacks ']'", line));
        const std::string name(trim(line.substr(1, line.size() - 2)));
        auto [it, inserted] = sections_.try_emplace(upper(name));
        if (!inserted) error(line_no, fmt::format("section [{}] appears twice (first on line {})", name, it->second.line));
        it->second.name = name;
        it->second.line = line_no;
        current = &it->second;
        continue;
      }
      const std::size_t eq = line.find('=');
      if (eq == std::string_view::npos)
        error(line_no, fmt::format("'{}' is neither a [section] nor key=value", line));
      if (!current) error(line_no, "key=value before the first [section]");
      const std::string key = lower(trim(line.substr(0, eq)));
      current->keys[key] = Value{std::string(trim(line.substr(eq + 1))), line_no};
    }
  }

  [[noreturn]] void error(int line, const std::string& what) const {
    throw EdsError(fmt::format("{}:{}: {}", name_, line, what));
  }

  const Section* section(const std::string& key) const {
    const auto it = sections_.find(key);
    return it == sections_.end() ? nullptr : &it->second;
  }

  static std::string text(const Section& s, const std::string& key) {
    const auto it = s.keys.find(key);
    return it == s.keys.end() ? std::string() : it->second.text;
  }

  std::uint64_t required_number(const Section& s, const std::string& key, std::uint64_t max) const {
    const auto it = s.keys.find(key);
    if (it == s.keys.end()) error(s.line, fmt::format("[{}]: {} is missing", s.name, key));
    const auto v = number(it->second.text);
    if (!v || *v > max)
      error(it->second.line,
            fmt::format("[{}] {}: '{}' is not a number in 0..0x{:X}", s.name, key, it->second.text, max));
    return *v;
  }

  std::optional<std::uint32_t> optional_number(const Section& s, const std::string& key,
                                               std::uint64_t max) const {
    if (!s.keys.count(key) || s.keys.at(key).text.empty()) return std::nullopt;
    return static_cast<std::uint32_t>(required_number(s, key, max));
  }

  EdsAccess access(const Section& s) const {
    const auto it = s.keys.find("accesstype");
    if (it == s.keys.end()) error(s.line, fmt::format("[{}]: AccessType is missing", s.name));
    const std::string a = lower(it->second.text);
    if (a == "ro") return EdsAccess::ro;
    if (a == "wo") return EdsAccess::wo;
    if (a == "rw") return EdsAccess::rw;
    if (a == "rwr") return EdsAccess::rwr;
    if (a == "rww") return EdsAccess::rww;
    if (a == "const") return EdsAccess::constant;
    error(it->second.line, fmt::format("[{}] AccessType: '{}' is not ro, wo, rw, rwr, rww or const",
                                       s.name, it->second.text));
  }

  EdsEntry entry(const Section& s, std::uint16_t index, std::uint8_t sub) const {
    EdsEntry e;
    e.index = index;
    e.subindex = sub;
    e.line = s.line;
    e.name = text(s, "parametername");
    e.data_type = static_cast<std::uint16_t>(required_number(s, "datatype", 0xFFFF));
    e.access = access(s);
    e.pdo_mappable = s.keys.count("pdomapping") && required_number(s, "pdomapping", 1) == 1;
    e.default_value = text(s, "defaultvalue");
    if (s.keys.count("parametervalue")) e.parameter_value = text(s, "parametervalue");
    return e;
  }

  EdsObject object(const Section& s) const {
    EdsObject o;
    o.index = static_cast<std::uint16_t>(*number("0x" + s.name));
    o.name = text(s, "parametername");
    o.line = s.line;
    o.object_type = s.keys.count("objecttype")
                        ? static_cast<std::uint8_t>(required_number(s, "objecttype", 0xFF))
                        : 7;
    if (o.object_type == 7) {
      o.entries.emplace(0, entry(s, o.index, 0));
      return o;
    }
    if (o.object_type != 8 && o.object_type != 9)
      error(s.keys.at("objecttype").line,
            fmt::format("[{}] ObjectType: {} is not 7 (VAR), 8 (ARRAY) or 9 (RECORD)", s.name,
                        o.object_type));
    const auto subs = required_number(s, "subnumber", 0xFF);
    const std::string prefix = upper(s.name) + "SUB";
    for (const auto& [key, sub] : sections_) {
      if (key.rfind(prefix, 0) != 0 || !hex_digits(key.substr(prefix.size()))) continue;
      const auto k = number("0x" + key.substr(prefix.size()));
      if (!k || *k > 0xFF) error(sub.line, fmt::format("[{}]: sub-index out of range", sub.name));
      o.entries.emplace(static_cast<std::uint8_t>(*k), entry(sub, o.index, static_cast<std::uint8_t>(*k)));
    }
    if (o.entries.size() != subs)
      error(s.keys.at("subnumber").line,
            fmt::format("[{}] SubNumber: {} sub-indices announced, {} described", s.name, subs,
                        o.entries.size()));
    return o;
  }

  std::string name_;
  std::map<std::string, Section> sections_;
};

}  // namespace

unsigned EdsEntry::size_bytes() const {
  switch (data_type) {
    case kEdsBoolean:
    case kEdsInteger8:
    case kEdsUnsigned8:
      return 1;
    case kEdsInteger16:
    case kEdsUnsigned16:
      return 2;
    case kEdsInteger32:
    case kEdsUnsigned32:
      return 4;
    default:
      return 0;
  }
}

std::optional<std::uint32_t> EdsEntry::value(std::uint8_t node) const {
  std::string v = parameter_value.value_or(default_value);
  std::uint64_t add = 0;
  const std::string key = "$NODEID";
  const std::size_t at = upper(v).find(key);
  if (at != std::string::npos) {
    add = node;
    v.erase(at, key.size());
    // "$NODEID+0x180" or "0x180+$NODEID": drop the '+' left beside it.
    std::string_view rest = trim(v);
    if (!rest.empty() && rest.front() == '+') rest.remove_prefix(1);
    if (!rest.empty() && rest.back() == '+') rest.remove_suffix(1);
    v = std::string(rest);
    if (trim(v).empty()) return static_cast<std::uint32_t>(add);
  }
  const auto n = number(v);
  if (!n || *n + add > 0xFFFFFFFFull) return std::nullopt;
  return static_cast<std::uint32_t>(*n + add);
}

const EdsObject* EdsFile::find(std::uint16_t index) const {
  const auto it = objects.find(index);
  return it == objects.end() ? nullptr : &it->second;
}

const EdsEntry* EdsFile::find(std::uint16_t index, std::uint8_t subindex) const {
  const EdsObject* o = find(index);
  if (!o) return nullptr;
  const auto it = o->entries.find(subindex);
  return it == o->entries.end() ? nullptr : &it->second;
}

EdsFile parse_eds(std::string_view text, const std::string& name) { return Parser(text, name).build(); }

EdsFile load_eds(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw EdsError(fmt::format("{}: cannot read the file", path));
  std::ostringstream s;
  s << in.rdbuf();
  return parse_eds(s.str(), path);
}

}  // namespace autoshaper::can_io
