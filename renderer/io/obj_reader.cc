#include "renderer/io/obj_reader.h"

#include <cmath>
#include <cstring>
#include <map>
#include <set>
#include <string>

namespace rendernode::renderer {
namespace {

bool IsSpace(char c) {
  return c == ' ' || c == '\t';
}

bool IsDigit(char c) {
  return static_cast<unsigned>(c - '0') < 10u;
}

// Where the run of spaces and tabs starting at `i` ends.
size_t SkipSpaces(std::string_view s, size_t i) {
  while (i < s.size() && IsSpace(s[i])) {
    ++i;
  }
  return i;
}

// Where the word (up to a space or tab) starting at `i` ends.
size_t SkipWord(std::string_view s, size_t i) {
  while (i < s.size() && !IsSpace(s[i])) {
    ++i;
  }
  return i;
}

// Calls visit(word) on each space- or tab-separated word of `s` in turn, until one returns
// false; returns whether none did.
template <typename Visit>
bool ForEachWord(std::string_view s, Visit visit) {
  for (size_t i = SkipSpaces(s, 0); i < s.size(); i = SkipSpaces(s, i)) {
    const size_t end = SkipWord(s, i);
    if (!visit(s.substr(i, end - i))) {
      return false;
    }
    i = end;
  }
  return true;
}

// A whole token [+-]digits[.digits][(e|E)[+-]digits] (or with no digit before the point) as
// tinyobjloader evaluates it: the digits summed into a double, those after the point scaled by
// a power of ten (a table for the first seven), an exponent applied as 5^e * 2^e, then rounded
// to float. Not the correctly rounded value: the same one, so both readers give the same mesh.
bool ParseReal(std::string_view s, float* out) {
  size_t i = 0;
  bool negative = false;
  if (i < s.size() && (s[i] == '+' || s[i] == '-')) {
    negative = s[i] == '-';
    ++i;
  }
  double mantissa = 0;
  int digits = 0;
  for (; i < s.size() && IsDigit(s[i]); ++i, ++digits) {
    mantissa = mantissa * 10 + (s[i] - '0');
  }
  if (i < s.size() && s[i] == '.') {
    static constexpr double kTenths[] = {1.0,    0.1,     0.01,     0.001,
                                         0.0001, 0.00001, 0.000001, 0.0000001};
    ++i;
    for (int read = 1; i < s.size() && IsDigit(s[i]); ++i, ++read, ++digits) {
      mantissa += (s[i] - '0') * (read < 8 ? kTenths[read] : std::pow(10.0, -read));
    }
  }
  if (digits == 0) {
    return false;
  }
  int exponent = 0;
  if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    bool exponent_negative = false;
    if (i < s.size() && (s[i] == '+' || s[i] == '-')) {
      exponent_negative = s[i] == '-';
      ++i;
    }
    int exponent_digits = 0;
    for (; i < s.size() && IsDigit(s[i]); ++i, ++exponent_digits) {
      if (exponent > 2147483647 / 10) {
        return false;
      }
      exponent = exponent * 10 + (s[i] - '0');
    }
    if (exponent_digits == 0) {
      return false;
    }
    exponent = exponent_negative ? -exponent : exponent;
  }
  if (i != s.size()) {
    return false;
  }
  const double magnitude =
      exponent != 0 ? std::ldexp(mantissa * std::pow(5.0, exponent), exponent) : mantissa;
  *out = static_cast<float>(negative ? -magnitude : magnitude);
  return true;
}

// Up to `most` whitespace-separated reals from `rest`; false unless there are at least `least`
// and every token is a number read whole.
bool ParseReals(std::string_view rest, int least, int most, float* values) {
  int count = 0;
  return ForEachWord(rest,
                     [&](std::string_view word) {
                       return count < most && ParseReal(word, &values[count++]);
                     }) &&
         count >= least;
}

// A face index: [+-]digits, one-based or negative (relative to the `count` defined so far),
// resolved to a zero-based index below `count`; false for anything else (tinyobjloader keeps
// out-of-range indices, for the loader to refuse, and fails on zero).
bool ParseIndex(std::string_view s, size_t* i, int count, int* index) {
  bool negative = false;
  if (*i < s.size() && (s[*i] == '+' || s[*i] == '-')) {
    negative = s[*i] == '-';
    ++*i;
  }
  int value = 0;
  int digits = 0;
  for (; *i < s.size() && IsDigit(s[*i]); ++*i, ++digits) {
    if (digits == 9) {
      return false;
    }
    value = value * 10 + (s[*i] - '0');
  }
  if (digits == 0 || value == 0) {
    return false;
  }
  *index = negative ? count - value : value - 1;
  return *index >= 0 && *index < count;
}

// One corner: v, v/vt, v//vn or v/vt/vn.
bool ParseCorner(std::string_view s, int vertices, int uvs, int normals, tinyobj::index_t* corner) {
  size_t i = 0;
  corner->normal_index = -1;
  corner->texcoord_index = -1;
  if (!ParseIndex(s, &i, vertices, &corner->vertex_index)) {
    return false;
  }
  if (i < s.size() && s[i] == '/') {
    ++i;
    if (i < s.size() && s[i] == '/') {
      ++i;
      if (!ParseIndex(s, &i, normals, &corner->normal_index)) {
        return false;
      }
    } else {
      if (!ParseIndex(s, &i, uvs, &corner->texcoord_index)) {
        return false;
      }
      if (i < s.size() && s[i] == '/') {
        ++i;
        if (!ParseIndex(s, &i, normals, &corner->normal_index)) {
          return false;
        }
      }
    }
  }
  return i == s.size();
}

// tinyobjloader's split of an mtllib line: on spaces, a backslash escaping the next character,
// the last (possibly empty) name always kept.
std::vector<std::string> MaterialLibraries(std::string_view rest) {
  std::vector<std::string> names;
  std::string name;
  bool escaping = false;
  for (const char c : rest) {
    if (escaping) {
      escaping = false;
    } else if (c == '\\') {
      escaping = true;
      continue;
    } else if (c == ' ') {
      if (!name.empty()) {
        names.push_back(name);
      }
      name.clear();
      continue;
    }
    name += c;
  }
  names.push_back(name);
  return names;
}

class Reader {
 public:
  Reader(tinyobj::MaterialReader& mtl,
         tinyobj::attrib_t* attrib,
         std::vector<tinyobj::shape_t>* shapes,
         std::vector<tinyobj::material_t>* materials)
      : mtl_(mtl), attrib_(*attrib), shapes_(*shapes), materials_(*materials) {}

  bool Line(std::string_view line);

  void Finish() { FlushShape(); }

 private:
  bool Face(std::string_view rest);
  void UseMaterial(std::string_view rest);
  void LoadLibraries(std::string_view rest);
  void Group(std::string_view statement);
  void Object(std::string_view rest);

  // A shape ends at `g` and `o` (and the file's end), kept if it has faces.
  void FlushShape() {
    if (!shape_.mesh.indices.empty()) {
      shape_.name = name_;
      shapes_.push_back(std::move(shape_));
    }
    shape_ = tinyobj::shape_t();
  }

  tinyobj::MaterialReader& mtl_;
  tinyobj::attrib_t& attrib_;
  std::vector<tinyobj::shape_t>& shapes_;
  std::vector<tinyobj::material_t>& materials_;
  std::map<std::string, int> material_ids_;
  std::set<std::string> libraries_;
  int material_ = -1;
  std::string name_;
  tinyobj::shape_t shape_;
};

bool Reader::Line(std::string_view line) {
  const size_t start = SkipSpaces(line, 0);
  if (start == line.size() || line[start] == '#') {
    return true;
  }
  const std::string_view s = line.substr(start);
  const auto second_is_space = [&](size_t at) { return s.size() > at && IsSpace(s[at]); };
  float xyz[4];
  if (s[0] == 'v' && second_is_space(1)) {
    if (!ParseReals(s.substr(2), 3, 4, xyz)) {  // x y z [w]; colours are left to tinyobj
      return false;
    }
    attrib_.vertices.insert(attrib_.vertices.end(), xyz, xyz + 3);
  } else if (s[0] == 'v' && s.size() > 1 && s[1] == 'n' && second_is_space(2)) {
    if (!ParseReals(s.substr(3), 3, 3, xyz)) {
      return false;
    }
    attrib_.normals.insert(attrib_.normals.end(), xyz, xyz + 3);
  } else if (s[0] == 'v' && s.size() > 1 && s[1] == 't' && second_is_space(2)) {
    if (!ParseReals(s.substr(3), 2, 3, xyz)) {  // u v [w]
      return false;
    }
    attrib_.texcoords.insert(attrib_.texcoords.end(), xyz, xyz + 2);
  } else if ((s[0] == 'v' && s.size() > 1 && s[1] == 'w' && second_is_space(2)) ||
             ((s[0] == 'l' || s[0] == 'p' || s[0] == 't') && second_is_space(1))) {
    return false;  // skin weights, lines, points, tags
  } else if (s[0] == 'f' && second_is_space(1)) {
    return Face(s.substr(2));
  } else if (s.substr(0, 6) == "usemtl") {
    UseMaterial(s.substr(6));
  } else if (s.substr(0, 6) == "mtllib" && second_is_space(6)) {
    LoadLibraries(s.substr(7));
  } else if (s[0] == 'g' && second_is_space(1)) {
    Group(s);
  } else if (s[0] == 'o' && second_is_space(1)) {
    Object(s.substr(2));
  }
  // Anything else (smoothing groups included) does not change the mesh.
  return true;
}

bool Reader::Face(std::string_view rest) {
  const int vertices = static_cast<int>(attrib_.vertices.size() / 3);
  const int normals = static_cast<int>(attrib_.normals.size() / 3);
  const int uvs = static_cast<int>(attrib_.texcoords.size() / 2);
  tinyobj::index_t corners[4];
  int count = 0;
  if (!ForEachWord(rest, [&](std::string_view word) {
        // Polygons of five corners or more are left to tinyobj (and its triangulation).
        return count < 4 && ParseCorner(word, vertices, uvs, normals, &corners[count++]);
      })) {
    return false;
  }
  std::vector<tinyobj::index_t>& indices = shape_.mesh.indices;
  if (count == 3) {
    indices.insert(indices.end(), corners, corners + 3);
    shape_.mesh.material_ids.push_back(material_);
    return true;
  }
  if (count != 4) {
    return false;
  }
  // Split along the shorter diagonal, in float arithmetic as tinyobjloader does.
  const auto position = [&](int c, int axis) {
    return attrib_.vertices[3 * static_cast<size_t>(corners[c].vertex_index) + axis];
  };
  float d02 = 0;
  float d13 = 0;
  for (int axis = 0; axis < 3; ++axis) {
    const float e02 = position(2, axis) - position(0, axis);
    const float e13 = position(3, axis) - position(1, axis);
    d02 = axis == 0 ? e02 * e02 : d02 + e02 * e02;
    d13 = axis == 0 ? e13 * e13 : d13 + e13 * e13;
  }
  static constexpr int kShort02[6] = {0, 1, 2, 0, 2, 3};
  static constexpr int kShort13[6] = {0, 1, 3, 1, 2, 3};
  for (const int c : d02 < d13 ? kShort02 : kShort13) {
    indices.push_back(corners[c]);
  }
  shape_.mesh.material_ids.insert(shape_.mesh.material_ids.end(), 2, material_);
  return true;
}

void Reader::UseMaterial(std::string_view rest) {
  const size_t begin = SkipSpaces(rest, 0);
  const std::string name(rest.substr(begin, SkipWord(rest, begin) - begin));
  const auto it = material_ids_.find(name);
  material_ = it != material_ids_.end() ? it->second : -1;
}

void Reader::LoadLibraries(std::string_view rest) {
  for (const std::string& file : MaterialLibraries(rest)) {
    if (libraries_.count(file) > 0) {
      continue;
    }
    std::string warn, err;
    if (mtl_(file, &materials_, &material_ids_, &warn, &err)) {
      libraries_.insert(file);
      break;
    }
  }
}

void Reader::Group(std::string_view statement) {
  FlushShape();
  // The statement's words after the `g`, joined by single spaces.
  std::string name;
  bool keyword = true;
  ForEachWord(statement, [&](std::string_view word) {
    if (!keyword) {
      name.append(name.empty() ? "" : " ").append(word);
    }
    keyword = false;
    return true;
  });
  name_ = std::move(name);
}

void Reader::Object(std::string_view rest) {
  FlushShape();
  name_ = std::string(rest);  // the rest of the line, spaces and all
}

}  // namespace

bool ReadObjFast(std::string_view text,
                 tinyobj::MaterialReader& mtl,
                 tinyobj::attrib_t* attrib,
                 std::vector<tinyobj::shape_t>* shapes,
                 std::vector<tinyobj::material_t>* materials) {
  // tinyobjloader sees a line only up to a NUL.
  if (std::memchr(text.data(), '\0', text.size()) != nullptr) {
    return false;
  }
  Reader reader(mtl, attrib, shapes, materials);
  // Lines end at \n, \r\n or a lone \r.
  for (size_t i = 0; i < text.size();) {
    size_t stop = i;
    while (stop < text.size() && text[stop] != '\n' && text[stop] != '\r') {
      ++stop;
    }
    if (!reader.Line(text.substr(i, stop - i))) {
      return false;
    }
    i = stop;
    if (i < text.size()) {
      i += text[i] == '\r' && i + 1 < text.size() && text[i + 1] == '\n' ? 2 : 1;
    }
  }
  reader.Finish();
  return true;
}

}  // namespace rendernode::renderer
