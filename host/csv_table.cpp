#include "csv_table.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

namespace silodem {

namespace {

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t')) s.pop_back();
  size_t k = 0;
  while (k < s.size() && (s[k] == ' ' || s[k] == '\t')) ++k;
  return s.substr(k);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream ss(line);
  for (std::string c; std::getline(ss, c, ',');) cells.push_back(trim(c));
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

}  // namespace

bool parse_number(const std::string& s, double& v) {
  try {
    size_t used = 0;
    v = std::stod(s, &used);
    return used == s.size();
  } catch (const std::exception&) {
    return false;
  }
}

NumericTable read_numeric_csv(const std::string& path, const std::vector<std::string>& required,
                              const std::vector<std::string>& numeric) {
  std::ifstream in(path);
  if (!in) throw CsvError(fmt::format("cannot open '{}'", path));
  NumericTable t;
  t.path = path;
  std::string line;
  if (!std::getline(in, line) || trim(line).empty())
    throw CsvError(fmt::format("{}: empty file (expected a header line)", path));
  t.header = split(trim(line));
  for (const std::string& h : t.header) {
    if (h.empty()) throw CsvError(fmt::format("{}:1: empty column name in the header", path));
    if (t.column.count(h)) throw CsvError(fmt::format("{}:1: column '{}' appears twice", path, h));
    t.column[h];
    t.text[h];
  }
  for (const std::string& r : required)
    if (!t.column.count(r))
      throw CsvError(fmt::format("{}: no column '{}' (header: {})", path, r, trim(line)));
  long lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (trim(line).empty()) continue;
    const std::vector<std::string> cells = split(trim(line));
    if (cells.size() != t.header.size())
      throw CsvError(fmt::format("{}:{}: {} cells, the header has {}", path, lineno, cells.size(),
                                 t.header.size()));
    for (size_t k = 0; k < cells.size(); ++k) {
      const std::string& name = t.header[k];
      const bool must = std::find(numeric.begin(), numeric.end(), name) != numeric.end();
      double v = std::numeric_limits<double>::quiet_NaN();
      if (!parse_number(cells[k], v)) {
        if (must)
          throw CsvError(fmt::format("{}:{}: column '{}' = '{}' is not a number", path, lineno,
                                     name, cells[k]));
        v = std::numeric_limits<double>::quiet_NaN();
      } else if (must && !std::isfinite(v)) {
        throw CsvError(
            fmt::format("{}:{}: column '{}' = '{}' is not finite", path, lineno, name, cells[k]));
      }
      t.column[name].push_back(v);
      t.text[name].push_back(cells[k]);
    }
    t.line.push_back(lineno);
  }
  return t;
}

}  // namespace silodem
