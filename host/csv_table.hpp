// Numeric CSV tables read by column name (the grains file, points.csv, J(N) lists).
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace silodem {

struct CsvError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

struct NumericTable {
  std::string path;
  std::vector<std::string> header;
  std::map<std::string, std::vector<double>> column;     // every column of the header
  std::map<std::string, std::vector<std::string>> text;  // the same cells as written
  std::vector<long> line;                                // file line of each row, for messages
  size_t rows() const { return line.size(); }
  bool has(const std::string& name) const { return column.count(name) > 0; }
};

// Whether all of `s` is one number (std::stod's syntax, "nan" and "inf" included); v is set.
bool parse_number(const std::string& s, double& v);

// Reads a comma-separated file whose first line names the columns. Every cell of the columns
// in `numeric` must be a finite number (an error names file, line, column and cell); cells of
// other columns are read as NaN when they are not numbers (text columns such as `backend`).
// Columns in `required` must exist. Blank lines are skipped.
NumericTable read_numeric_csv(const std::string& path, const std::vector<std::string>& required,
                              const std::vector<std::string>& numeric);

}  // namespace silodem
