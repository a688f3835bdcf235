// Tests of the OBJ reader and writer (ooc/io/obj_io.h). Format reference: Wavefront OBJ, Appendix
// B1 of the Advanced Visualizer manual.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "core/error.h"
#include "ooc/io/obj_io.h"
#include "ooc/stream_test_util.h"

namespace meshpipe {
namespace {

using test::CollectingSink;
using test::read_error_of;
using test::TempFile;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Reads `text` written to a temporary OBJ file.
CollectingSink read_text(const std::string& text, const ReadOptions& options = {}) {
  TempFile file("t.obj");
  file.write(text);
  CollectingSink sink;
  ReadStats stats = read_obj(file.path(), sink, options);
  EXPECT_TRUE(sink.errors.empty()) << sink.errors.front();
  EXPECT_EQ(sink.begins, 1);
  EXPECT_EQ(sink.ends, 1);
  EXPECT_EQ(stats.faces, sink.stats.faces);
  return sink;
}

/// The message of the FormatError reading `text` throws, with the temp file name replaced by
/// "FILE" (empty if nothing is thrown).
std::string read_error(const std::string& text, bool lenient = false) {
  return read_error_of(read_obj, "bad.obj", text, lenient);
}

std::vector<double> nan3() {
  return {kNaN, kNaN, kNaN};
}

std::vector<double> cat(std::initializer_list<std::vector<double>> parts) {
  std::vector<double> r;
  for (const auto& p : parts) r.insert(r.end(), p.begin(), p.end());
  return r;
}

TEST(ObjRead, AllFourFaceFormsExactStream) {
  CollectingSink s = read_text(
      "# made by hand\n"
      "#  indented\n"
      "#\n"
      "v 0 0 0\n"
      "v 1 0 0\n"
      "v 1 1 0\n"
      "v 0 1 0.5\n"
      "vt 0 0\n"
      "vt 1 0\n"
      "vt 1 1 0\n"
      "vn 0 0 1\n"
      "vn 0 1 0\n"
      "# not a header comment\n"
      "f 1 2 3\n"
      "f 1/1 2/2 3/3\n"
      "f 1//1 2//2 3//1\n"
      "f 1/1/2 2/2/2 3/3/1 4/1/1\n");
  const StreamHeader& h = s.header;
  EXPECT_EQ(h.precision, Precision::Float64);
  EXPECT_EQ(h.vertex_count, 4u);
  EXPECT_EQ(h.face_count, 4u);
  EXPECT_EQ(h.metadata.source_format, "obj");
  EXPECT_EQ(h.metadata.comments, (std::vector<std::string>{"made by hand", " indented", ""}));
  EXPECT_TRUE(h.metadata.vertex_attributes.empty());
  EXPECT_TRUE(h.metadata.face_attributes.empty());
  ASSERT_EQ(h.metadata.corner_attributes.size(), 2u);
  EXPECT_EQ(h.metadata.corner_attributes[0].name, "texcoord");
  EXPECT_EQ(h.metadata.corner_attributes[0].components, 2);
  EXPECT_EQ(h.metadata.corner_attributes[1].name, "normal");
  EXPECT_EQ(h.metadata.corner_attributes[1].components, 3);

  EXPECT_TRUE(test::same_bits(s.positions, {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.5}));
  EXPECT_EQ(s.faces,
            (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {0, 1, 2}, {0, 1, 2}, {0, 1, 2, 3}}));
  EXPECT_TRUE(test::same_bits(s.corner_attrs[0], {kNaN, kNaN, kNaN, kNaN, kNaN, kNaN,  //
                                                  0,    0,    1,    0,    1,    1,     //
                                                  kNaN, kNaN, kNaN, kNaN, kNaN, kNaN,  //
                                                  0,    0,    1,    0,    1,    1,    0, 0}));
  std::vector<double> z = {0, 0, 1}, y = {0, 1, 0};
  EXPECT_TRUE(test::same_bits(s.corner_attrs[1], cat({nan3(), nan3(), nan3(),  //
                                                      nan3(), nan3(), nan3(),  //
                                                      z, y, z,                 //
                                                      y, y, z, z})));
  EXPECT_EQ(s.stats.vertices, 4u);
  EXPECT_EQ(s.stats.faces, 4u);
  EXPECT_EQ(s.stats.ignored_lines, 0u);
}

TEST(ObjRead, NoCornerAttributesWithoutVtOrVnInFaces) {
  // vt and vn lines alone do not make corner attributes: the faces must use them.
  CollectingSink s = read_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1 2 3\n");
  EXPECT_TRUE(s.header.metadata.corner_attributes.empty());
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
}

TEST(ObjRead, QuadsAndNgons) {
  CollectingSink s = read_text(
      "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\n"
      "f 1 2 5 6\n"
      "f 2 3 4 5\n"
      "f 1 2 3 4 5\n"
      "f 1 2 3 4 5 6 7\n");
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{
                         {0, 1, 4, 5}, {1, 2, 3, 4}, {0, 1, 2, 3, 4}, {0, 1, 2, 3, 4, 5, 6}}));
}

TEST(ObjRead, NegativeIndicesAreRelativeToWhatIsDefinedSoFar) {
  CollectingSink s = read_text(
      "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "vt 0 0\nvt 1 0\nvt 0 1\n"
      "f -3/-3 -2/-2 -1/-1\n"
      "v 1 1 0\n"
      "vt 1 1\n"
      "f -3/-3 -1/-1 -2/-2\n"
      "f 2/2 -1/-1 3/-2\n");
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {1, 3, 2}, {1, 3, 2}}));
  EXPECT_TRUE(test::same_bits(s.corner_attrs[0], {0, 0, 1, 0, 0, 1,  //
                                                  1, 0, 1, 1, 0, 1,  //
                                                  1, 0, 1, 1, 0, 1}));
}

TEST(ObjRead, MtllibAndUsemtl) {
  CollectingSink s = read_text(
      "mtllib scan.mtl extra.mtl\n"
      "mtllib scan.mtl\n"
      "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "f 1 2 3\n"
      "usemtl stone\n"
      "f 1 2 3\n"
      "usemtl moss green\n"
      "f 1 2 3\n"
      "usemtl stone\n"
      "f 1 2 3\n"
      "f 1 2 3\n");
  const FileMetadata& md = s.header.metadata;
  EXPECT_EQ(md.mtllibs, (std::vector<std::string>{"scan.mtl", "extra.mtl"}));
  EXPECT_EQ(md.materials, (std::vector<std::string>{"stone", "moss green"}));
  ASSERT_EQ(md.face_attributes.size(), 1u);
  EXPECT_EQ(md.face_attributes[0].name, "material");
  EXPECT_EQ(md.face_attributes[0].components, 1);
  EXPECT_EQ(md.face_attributes[0].file_type, ScalarType::Int32);
  EXPECT_EQ(s.face_attrs[0], (std::vector<double>{-1, 0, 1, 0, 0}));
  EXPECT_EQ(s.stats.ignored_lines, 0u);
}

TEST(ObjRead, NoMaterialAttributeWithoutUsemtl) {
  CollectingSink s = read_text("mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_EQ(s.header.metadata.mtllibs, (std::vector<std::string>{"a.mtl"}));
  EXPECT_TRUE(s.header.metadata.face_attributes.empty());
}

TEST(ObjRead, OtherStatementsAreIgnoredAndCounted) {
  CollectingSink s = read_text(
      "o object\n"
      "g group\n"
      "s 1\n"
      "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "vp 0.5 0.5\n"
      "l 1 2\n"
      "p 3\n"
      "cstype bezier\n"
      "curv 0 1 1 2\n"
      "s off\n"
      "\n"
      "   \t\n"
      "f 1 2 3\n");
  EXPECT_EQ(s.stats.ignored_lines, 9u);
  EXPECT_EQ(s.n_vertices(), 3u);
  EXPECT_EQ(s.n_faces(), 1u);
  EXPECT_TRUE(s.header.metadata.comments.empty());
}

TEST(ObjRead, CrlfGivesTheSameStreamAsLf) {
  std::string lf =
      "# comment\nmtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25 0.5\nvn 0 0 1\n"
      "usemtl a\nf 1/1/1 2/1/1 3/1/1\ng x\n";
  std::string crlf;
  for (char c : lf) {
    if (c == '\n') crlf += '\r';
    crlf += c;
  }
  CollectingSink a = read_text(lf), b = read_text(crlf);
  EXPECT_EQ(test::stream_difference(a, b), "");
  EXPECT_EQ(b.header.metadata.comments, (std::vector<std::string>{"comment"}));
  EXPECT_EQ(b.header.metadata.materials, (std::vector<std::string>{"a"}));
  EXPECT_EQ(b.stats.ignored_lines, 1u);
}

TEST(ObjRead, LastLineWithoutNewlineAndByteOrderMark) {
  CollectingSink s = read_text("\xEF\xBB\xBFv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3");
  EXPECT_EQ(s.n_vertices(), 3u);
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
}

TEST(ObjRead, BackslashContinuesALine) {
  CollectingSink s = read_text(
      "# a comment ending in a backslash C:\\scans\\\n"
      "v 0 \\\n"
      "  0 0\n"
      "v 1 0 0\nv 0 1 0\nv 1 1 0\n"
      "f 1 2 \\  \r\n"
      "3 \\\n"
      "4\n"
      "f 1 2 3\n");
  EXPECT_EQ(s.header.metadata.comments,
            (std::vector<std::string>{"a comment ending in a backslash C:\\scans\\"}));
  EXPECT_EQ(s.n_vertices(), 4u);
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2, 3}, {0, 1, 2}}));
}

TEST(ObjRead, ErrorsAfterAContinuationNameTheFirstLine) {
  EXPECT_EQ(read_error("v 0 0 0\nv 1 \\\n 2 x\n"),
            "FILE:line 2: malformed number \"x\" at column 9");
}

TEST(ObjRead, TrailingCommentsOnDataLines) {
  CollectingSink s = read_text(
      "v 0 0 0 # origin\nv 1 0 0 #x\nv 0 1 0\t# y\nvn 0 0 1 # up\n"
      "f 1 2 3 # 1/1/1 would be a texcoord\n");
  EXPECT_TRUE(test::same_bits(s.positions, {0, 0, 0, 1, 0, 0, 0, 1, 0}));
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
  EXPECT_TRUE(s.header.metadata.corner_attributes.empty());
  EXPECT_EQ(read_error("v 1 0 0#x\n"), "FILE:line 1: malformed number \"0#x\" at column 7");
}

TEST(ObjRead, LinesCrossingAndExceedingTheReadBuffer) {
  // A 5 MiB comment (longer than the 4 MiB read buffer), then 7 MiB of vertices and faces so
  // that many lines cross buffer ends.
  std::string comment(5 << 20, 'c');
  std::string text = "# " + comment + "\n";
  const int n = 300000;
  for (int i = 0; i < n; ++i) {
    text += "v " + std::to_string(i) + ".5 -" + std::to_string(i) + " 0.25\n";
  }
  for (int i = 1; i + 2 <= n; i += 3) {
    text += "f " + std::to_string(i) + " " + std::to_string(i + 1) + " \\\n " +
            std::to_string(i + 2) + "\n";
  }
  ASSERT_GT(text.size(), size_t(12) << 20);
  CollectingSink s = read_text(text);
  ASSERT_EQ(s.header.metadata.comments.size(), 1u);
  EXPECT_TRUE(s.header.metadata.comments[0] == comment);
  ASSERT_EQ(s.n_vertices(), size_t(n));
  ASSERT_EQ(s.n_faces(), size_t(n / 3));
  bool ok = true;
  for (int i = 0; i < n && ok; ++i) {
    ok = s.positions[3 * i] == i + 0.5 && s.positions[3 * i + 1] == -double(i) &&
         s.positions[3 * i + 2] == 0.25;
  }
  for (int f = 0; f < n / 3 && ok; ++f) {
    ok = s.faces[f] ==
         std::vector<uint64_t>{uint64_t(3 * f), uint64_t(3 * f + 1), uint64_t(3 * f + 2)};
  }
  EXPECT_TRUE(ok);
}

TEST(ObjRead, VertexColorsAndWeights) {
  CollectingSink s = read_text(
      "v 0 0 0 1 0.5 0\n"
      "v 1 0 0\n"
      "v 0 1 0 1\n"
      "v 0 0 1 0.2\n"
      "f 1 2 3\n");
  ASSERT_EQ(s.header.metadata.vertex_attributes.size(), 1u);
  const AttributeSpec& c = s.header.metadata.vertex_attributes[0];
  EXPECT_EQ(c.name, "color");
  EXPECT_EQ(c.components, 3);
  EXPECT_EQ(c.file_type, ScalarType::Float32);
  EXPECT_TRUE(test::same_bits(s.vertex_attrs[0], cat({{1, 0.5, 0}, nan3(), nan3(), nan3()})));
  EXPECT_TRUE(test::same_bits(s.positions, {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1}));
  ASSERT_EQ(s.stats.warnings.size(), 1u);  // the w of 0.2, once
  EXPECT_NE(s.stats.warnings[0].find("line 4"), std::string::npos);
}

TEST(ObjRead, NumberSyntax) {
  CollectingSink s = read_text(
      "v +1.5 -2.5e3 .25\n"
      "v 1E-300 -0 123456789.123456789\n"
      "v 0.1\t0.2   0.3\n"
      "f 1 2 3\n");
  EXPECT_TRUE(test::same_bits(
      s.positions, {1.5, -2500.0, 0.25, 1e-300, -0.0, 123456789.123456789, 0.1, 0.2, 0.3}));
}

TEST(ObjRead, AttributeValuesAreRoundedToFloat) {
  CollectingSink s = read_text(
      "v 0.123456789012 0 0 0.123456789012 0.5 1\nv 1 0 0\nv 0 1 0\n"
      "vt 0.123456789012 0.1\nvn 0.1 0.2 0.3\nf 1/1/1 2/1/1 3/1/1\n");
  EXPECT_EQ(s.positions[0], 0.123456789012);  // positions stay doubles
  EXPECT_EQ(s.vertex_attrs[0][0], double(0.123456789012f));
  EXPECT_EQ(s.corner_attrs[0][0], double(0.123456789012f));
  EXPECT_EQ(s.corner_attrs[0][1], double(0.1f));
  EXPECT_TRUE(
      test::same_bits(std::vector<double>(s.corner_attrs[1].begin(), s.corner_attrs[1].begin() + 3),
                      {double(0.1f), double(0.2f), double(0.3f)}));
}

TEST(ObjRead, InterleavedVerticesAndFacesKeepTheContract) {
  ReadOptions options;
  options.batch_size = 2;
  CollectingSink s = read_text(
      "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "f 1 2 3\n"
      "v 1 1 0\n"
      "f 2 4 3\n"
      "f 1 2 4\n"
      "v 2 2 0\nv 3 3 0\n"
      "f 4 5 6\n",
      options);
  // Vertex batches go out when full; a face batch first flushes the pending vertices.
  EXPECT_EQ(s.events, (std::vector<std::string>{"v 0 2", "v 2 2", "f 0 2", "v 4 2", "f 2 2"}));
  EXPECT_EQ(s.faces,
            (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {1, 3, 2}, {0, 1, 3}, {3, 4, 5}}));
}

TEST(ObjRead, ProgressAndCancel) {
  std::string text;
  for (int i = 0; i < 100; ++i) text += "v " + std::to_string(i) + " 0 0\n";
  for (int i = 1; i + 2 <= 100; ++i) {
    text +=
        "f " + std::to_string(i) + " " + std::to_string(i + 1) + " " + std::to_string(i + 2) + "\n";
  }
  TempFile file("progress.obj");
  file.write(text);
  ReadOptions options;
  options.batch_size = 10;
  std::vector<double> seen;
  options.progress = [&](double f) {
    seen.push_back(f);
    return true;
  };
  CollectingSink sink;
  read_obj(file.path(), sink, options);
  ASSERT_GE(seen.size(), 20u);  // at least once per batch
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_EQ(seen.back(), 1.0);

  int calls = 0;
  options.progress = [&](double) { return ++calls < 3; };
  CollectingSink cancelled;
  EXPECT_THROW(read_obj(file.path(), cancelled, options), Cancelled);
  EXPECT_EQ(cancelled.ends, 0);
}

TEST(ObjRead, LenientLeavesCountsOpen) {
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", options);
  EXPECT_FALSE(s.header.vertex_count.has_value());
  EXPECT_FALSE(s.header.face_count.has_value());
}

// ---------------------------------------------------------------- errors

const char* kTri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

TEST(ObjErrors, ForwardAndOutOfRangeIndices) {
  std::string t = kTri;
  EXPECT_EQ(read_error(t + "f 1 2 4\nv 1 1 0\n"),
            "FILE:line 4: face refers to vertex 4 but only 3 vertices are defined so far");
  EXPECT_EQ(read_error(t + "f -4 2 3\n"),
            "FILE:line 4: face refers to vertex -4 (relative) but only 3 vertices are defined "
            "so far");
  EXPECT_EQ(read_error(t + "vt 0 0\nf 1/1 2/2 3/1\n"),
            "FILE:line 5: face refers to texture coordinate 2 but only 1 are defined so far");
  EXPECT_EQ(read_error(t + "vn 0 0 1\nf 1//1 2//1 3//-2\n"),
            "FILE:line 5: face refers to normal -2 (relative) but only 1 are defined so far");
}

TEST(ObjErrors, LenientSkipsBadFaces) {
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_text(std::string(kTri) +
                                   "vt 0 0\n"
                                   "f 1 2 4\n"
                                   "f 1/1 2/1 3/1\n"
                                   "f 1/1 2/2 3/1\n"
                                   "f 1 2\n"
                                   "f 3 2 1\n",
                               options);
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {2, 1, 0}}));
  EXPECT_TRUE(test::same_bits(s.corner_attrs[0], cat({{0, 0, 0, 0, 0, 0}, nan3(), nan3()})));
  EXPECT_EQ(s.stats.skipped_faces, 3u);
  EXPECT_EQ(s.stats.faces, 2u);
}

TEST(ObjErrors, IndexZeroAndMalformedCorners) {
  std::string t = kTri;
  EXPECT_EQ(read_error(t + "f 1 0 3\n"),
            "FILE:line 4: index 0 in face corner \"0\" at column 5 (OBJ indices start at 1)");
  EXPECT_EQ(read_error(t + "f 1 2a 3\n"), "FILE:line 4: malformed face corner \"2a\" at column 5");
  EXPECT_EQ(read_error(t + "f 1/x 2 3\n"),
            "FILE:line 4: malformed face corner \"1/x\" at column 3");
  EXPECT_EQ(read_error(t + "vt 0 0\nf 1/1/ 2/1/ 3/1/\n"), "");  // an empty vn slot: none
  EXPECT_EQ(read_error(t + "f 1//1/2 2 3\n"),
            "FILE:line 4: malformed face corner \"1//1/2\" at column 3");
  // Syntax errors stay fatal under lenient.
  EXPECT_EQ(read_error(t + "f 1 2a 3\n", true),
            "FILE:line 4: malformed face corner \"2a\" at column 5");
}

TEST(ObjErrors, FacesWithFewerThanThreeCorners) {
  EXPECT_EQ(read_error(std::string(kTri) + "f 1 2\n"),
            "FILE:line 4: a face needs at least 3 vertices, found 2");
  EXPECT_EQ(read_error(std::string(kTri) + "f\n"),
            "FILE:line 4: a face needs at least 3 vertices, found 0");
  EXPECT_EQ(read_error(std::string(kTri) + "f 1 2\n", true), "");
}

TEST(ObjErrors, NonFiniteCoordinates) {
  EXPECT_EQ(read_error("v 0 0 0\nv nan 0 0\n"),
            "FILE:line 2: vertex 2 has a NaN or infinite coordinate");
  EXPECT_EQ(read_error("v 0 0 -inf\n"), "FILE:line 1: vertex 1 has a NaN or infinite coordinate");
  EXPECT_EQ(read_error("v 0 0 1e999\n"), "FILE:line 1: number out of range \"1e999\" at column 7");
}

TEST(ObjErrors, LenientSkipsNonFiniteVerticesAndRenumbers) {
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_text(
      "v 0 0 0\n"
      "v nan 0 0\n"
      "v 1 0 0\n"
      "v 0 1 0\n"
      "v 0 inf 0\n"
      "v 1 1 0\n"
      "f 1 3 4\n"      // -> 0 1 2
      "f 1 2 3\n"      // uses the skipped vertex 2
      "f 3 6 4\n"      // -> 1 3 2
      "f -1 -2 -4\n",  // 6 5 3: uses the skipped vertex 5
      options);
  EXPECT_TRUE(test::same_bits(s.positions, {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}));
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {1, 3, 2}}));
  EXPECT_EQ(s.stats.skipped_vertices, 2u);
  EXPECT_EQ(s.stats.skipped_faces, 2u);
  EXPECT_EQ(s.stats.vertices, 4u);
}

TEST(ObjErrors, MalformedNumbersNameTokenAndColumn) {
  EXPECT_EQ(read_error("v 1.0 2.x 3\n"), "FILE:line 1: malformed number \"2.x\" at column 7");
  EXPECT_EQ(read_error("v 0 0 0\nvt 0.5 --1\n"),
            "FILE:line 2: malformed number \"--1\" at column 8");
  EXPECT_EQ(read_error("vn 1,0 0 0\n"), "FILE:line 1: malformed number \"1,0\" at column 4");
  EXPECT_EQ(read_error("v 0 0 0\n\tv 1 2 3e\n"),
            "FILE:line 2: malformed number \"3e\" at column 8");
  EXPECT_EQ(read_error("v 1.0 2.x 3\n", true), "FILE:line 1: malformed number \"2.x\" at column 7");
}

TEST(ObjErrors, WrongNumberCounts) {
  EXPECT_EQ(read_error("v 1 2\n"),
            "FILE:line 1: a vertex needs 3, 4 (x y z w) or 6 (x y z r g b) numbers, found 2");
  EXPECT_EQ(read_error("v 1 2 3 4 5\n"),
            "FILE:line 1: a vertex needs 3, 4 (x y z w) or 6 (x y z r g b) numbers, found 5");
  EXPECT_EQ(read_error("v 1 2 3 4 5 6 7\n"),
            "FILE:line 1: a vertex needs 3, 4 (x y z w) or 6 (x y z r g b) numbers, found more "
            "than 6");
  EXPECT_EQ(read_error("vn 1 2\n"), "FILE:line 1: a normal needs 3 numbers, found 2");
  EXPECT_EQ(read_error("vt\n"), "FILE:line 1: a texture coordinate needs 1 to 3 numbers, found 0");
  EXPECT_EQ(read_error("usemtl  \n"), "FILE:line 1: usemtl without a material name");
}

TEST(ObjErrors, MissingFileIsAnIoError) {
  CollectingSink sink;
  auto missing = std::filesystem::temp_directory_path() / "meshpipe_no_such_file_4711.obj";
  EXPECT_THROW(read_obj(missing.string(), sink), IoError);
  ReadOptions options;
  options.batch_size = 0;
  EXPECT_THROW(read_obj(missing.string(), sink, options), InvalidArgument);
}

// ---------------------------------------------------------------- writer

/// Reads `path`, writes it with ObjWriter, reads that back; expects identical streams.
void expect_round_trip(const std::string& text) {
  TempFile in("in.obj"), out("out.obj");
  in.write(text);
  CollectingSink first, second;
  ObjWriter writer(out.path());
  read_obj(in.path(), first);
  read_obj(in.path(), writer);
  EXPECT_TRUE(writer.dropped_attributes().empty());
  read_obj(out.path(), second);
  EXPECT_EQ(test::stream_difference(first, second), "") << out.read();
  EXPECT_EQ(second.stats.ignored_lines, 0u);
}

TEST(ObjWrite, RoundTripIsExact) {
  expect_round_trip(
      "# scan 17\n"
      "#\n"
      "#   spaced  \n"
      "mtllib a.mtl\n"
      "mtllib b c.mtl\n"
      "v 0.1 0.2 0.30000000000000004 0.25 0.5 1\n"
      "v 1e-300 -0 123456789.123456789\n"
      "v 3.141592653589793 2.718281828459045 1.4142135623730951\n"
      "v 1 1 1\n"
      "vt 0.1 0.9\nvt 0.100000001490116 1\nvn 0 0 1\nvn 0.57735 0.57735 0.57735\n"
      "g ignored\n"
      "f 1 2 3\n"
      "usemtl red\n"
      "f 1/1 2/2 3/1\n"
      "usemtl blue\n"
      "f 1//1 2//2 4//2\n"
      "usemtl red\n"
      "f 1/1/1 2/2/2 3/1/1 4/2/1\n"
      "f 4/2/2 3/1/2 2/2/2 1/1/1\n");
}

TEST(ObjWrite, RoundTripOfAPlainMesh) {
  expect_round_trip("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n");
}

TEST(ObjWrite, RoundTripOfTheBunny) {
  std::string bunny = std::string(MESHPIPE_SHARED_DATA) + "/bunny.obj";
  if (!std::filesystem::exists(bunny)) GTEST_SKIP() << bunny << " is not there";
  CollectingSink first, second;
  ReadStats stats = read_obj(bunny, first);
  EXPECT_EQ(stats.vertices, 35947u);
  EXPECT_EQ(stats.faces, 69451u);
  EXPECT_EQ(first.header.metadata.comments.size(), 11u);
  TempFile out("bunny.obj");
  ObjWriter writer(out.path());
  read_obj(bunny, writer);
  read_obj(out.path(), second);
  EXPECT_EQ(test::stream_difference(first, second), "");
}

/// A hand-made stream; add_face() appends a face.
struct HandStream : CollectingSink {
  void add_face(std::vector<uint64_t> f) { faces.push_back(std::move(f)); }
  void run(MeshSink& sink) const { test::replay(*this, sink); }
};

TEST(ObjWrite, PositionsReadBackAsTheSameDoubles) {
  HandStream m;
  m.header.precision = Precision::Float32;  // not used: read_obj reads doubles
  m.positions = {double(0.1f), double(1.5f), 0.1, 0, -0.0, 0, 1, 1, 1e-310};
  m.add_face({0, 1, 2});
  TempFile out("f32.obj");
  ObjWriter writer(out.path());
  m.run(writer);
  EXPECT_EQ(out.read(), "v 0.10000000149011612 1.5 0.1\nv 0 -0 0\nv 1 1 1e-310\nf 1 2 3\n");
  CollectingSink back;
  read_obj(out.path(), back);
  EXPECT_TRUE(test::same_bits(back.positions, m.positions));
}

TEST(ObjWrite, FloatAttributesAreWrittenShortAndReadBackExactly) {
  HandStream m;
  m.header.metadata.vertex_attributes = {{"color", 3, ScalarType::Float32, {}}};
  m.header.metadata.corner_attributes = {{"texcoord", 2, ScalarType::Float32, {}},
                                         {"normal", 3, ScalarType::Float64, {}}};
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  m.vertex_attrs = {{double(0.1f), double(0.2f), 0.3, 0, 0, 0, 1, 1, 1}};
  m.add_face({0, 1, 2});
  m.corner_attrs = {{double(0.7f), 0.7, 0, 0, 1, 1}, {double(0.6f), 0, 0, 0, 0, 1, 0, 0, 1}};
  TempFile out("attrs.obj");
  ObjWriter writer(out.path());
  m.run(writer);
  EXPECT_EQ(out.read(),
            "v 0 0 0 0.1 0.2 0.3\nv 1 0 0 0 0 0\nv 0 1 0 1 1 1\n"
            "vt 0.7 0.7\nvt 0 0\nvt 1 1\n"
            "vn 0.6000000238418579 0 0\nvn 0 0 1\n"
            "f 1/1/1 2/2/2 3/3/2\n");
  CollectingSink back;
  read_obj(out.path(), back);
  // Floats come back exactly; 0.3 and 0.7 (not floats) rounded to float.
  EXPECT_TRUE(test::same_bits(back.vertex_attrs[0],
                              {double(0.1f), double(0.2f), double(0.3f), 0, 0, 0, 1, 1, 1}));
  EXPECT_TRUE(test::same_bits(back.corner_attrs[0], {double(0.7f), double(0.7f), 0, 0, 1, 1}));
  EXPECT_TRUE(test::same_bits(back.corner_attrs[1], {double(0.6f), 0, 0, 0, 0, 1, 0, 0, 1}));
}

TEST(ObjWrite, AttributesOtherThanObjCanHoldAreDroppedAndListed) {
  HandStream m;
  m.header.metadata.comments = {"two\nlines"};
  m.header.metadata.materials = {"only"};
  m.header.metadata.vertex_attributes = {{"quality", 1, ScalarType::Float32, {"quality"}},
                                         {"normal", 3, ScalarType::Float32, {"nx", "ny", "nz"}}};
  m.header.metadata.face_attributes = {{"normal", 3, ScalarType::Float32, {"nx", "ny", "nz"}},
                                       {"material", 1, ScalarType::Int32, {"material"}}};
  m.header.metadata.corner_attributes = {{"uv2", 2, ScalarType::Float32, {}}};
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
  m.vertex_attrs = {{1, 2, 3, 4}, {0, 0, 1, 0, 0, 1, kNaN, kNaN, kNaN, 0, 0, 1}};
  m.add_face({0, 1, 2});
  m.add_face({1, 3, 2});
  m.add_face({0, 1, 3});
  m.add_face({0, 3, 2});
  m.face_attrs = {{0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1}, {-1, 0, 3, -1}};
  m.corner_attrs = {std::vector<double>(24, 0.5)};
  TempFile out("drop.obj");
  ObjWriter writer(out.path());
  m.run(writer);
  EXPECT_EQ(writer.dropped_attributes(),
            (std::vector<std::string>{"vertex:quality", "face:normal", "corner:uv2"}));
  EXPECT_EQ(out.read(),
            "# two lines\n"
            "v 0 0 0\nvn 0 0 1\n"
            "v 1 0 0\nvn 0 0 1\n"
            "v 0 1 0\nvn 0 0 0\n"
            "v 1 1 0\nvn 0 0 1\n"
            "f 1//1 2//2 3\n"
            "usemtl only\n"
            "f 2//2 4//4 3\n"
            "usemtl material_3\n"
            "f 1//1 2//2 4//4\n"
            "f 1//1 4//4 3\n");
}

TEST(ObjWrite, CornerValuesAreSharedWithinABatch) {
  HandStream m;
  m.header.metadata.corner_attributes = {{"texcoord", 2, ScalarType::Float32, {"u", "v"}},
                                         {"normal", 3, ScalarType::Float64, {}}};
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
  m.add_face({0, 1, 2});
  m.add_face({1, 3, 2});
  m.corner_attrs = {{0, 0, 1, 0, 0, 1, 1, 0, 1, 1, kNaN, kNaN},
                    {0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, -1, 0, 0, 1, 0, 0, 1}};
  TempFile out("shared.obj");
  ObjWriter writer(out.path());
  m.run(writer);
  EXPECT_EQ(out.read(),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
            "vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n"
            "vn 0 0 1\nvn 0 0 -1\n"
            "f 1/1/1 2/2/1 3/3/1\n"
            "f 2/2/2 4/4/1 3//1\n");
}

TEST(ObjWrite, FaceBeforeItsVerticesIsRejected) {
  HandStream m;
  m.positions = {0, 0, 0, 1, 0, 0};
  m.add_face({0, 1, 2});
  TempFile out("bad.obj");
  ObjWriter writer(out.path());
  EXPECT_THROW(m.run(writer), InvalidArgument);
}

TEST(ObjWrite, UnwritableFileIsAnIoError) {
  HandStream m;
  ObjWriter writer(
      (std::filesystem::temp_directory_path() / "no_such_dir_4711" / "x.obj").string());
  EXPECT_THROW(m.run(writer), IoError);
}

}  // namespace
}  // namespace meshpipe
