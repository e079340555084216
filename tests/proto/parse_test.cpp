// Client message parsing: a table of bad inputs, each with its error code, field and recovered id, and the
// defaults and values of good inputs.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "iso/proto/messages.h"

using namespace iso::proto;

namespace {

const std::string kCam = R"("camera":{"eye":[100,100,100],"target":[0,0,0]})";
/// A render request with `extra` fields appended (or a different camera when `camera` is given).
std::string render(const std::string& extra = "", const std::string& camera = kCam) {
  return R"({"type":"render","id":7,"dataset":"foot",)" + camera + (extra.empty() ? "" : "," + extra) + "}";
}
std::string cam(const std::string& fields) { return R"("camera":{)" + fields + "}"; }

struct Bad {
  const char* name;
  std::string text;
  ErrorCode code;
  std::string field;
  std::optional<std::int64_t> id;
  std::string says = {};  ///< a part of the message, where two checks could give the same code and field
};

ProtocolError parse_error_of(const std::string& text, const Limits& limits = {}) {
  try {
    parse_client_message(text, limits);
  } catch (const ProtocolError& e) {
    return e;
  }
  ADD_FAILURE() << "no error for " << text.substr(0, 200);
  return ProtocolError(ErrorCode::internal, "<none>", "no error");
}

}  // namespace

TEST(ProtoParse, BadInputsGiveTheirCodeFieldAndId) {
  const auto B = ErrorCode::bad_request;
  const std::string huge_pad(64 * 1024, 'x');
  const std::vector<Bad> table = {
      {"truncated JSON", R"({"type":"render",)", ErrorCode::bad_json, "", std::nullopt},
      {"empty text", "", ErrorCode::bad_json, "", std::nullopt},
      {"not an object", "[1,2,3]", ErrorCode::bad_json, "", std::nullopt},
      {"NaN literal", render("", cam(R"("eye":[NaN,0,0],"target":[0,0,0])")), ErrorCode::bad_json, "", std::nullopt},
      {"type missing", R"({"id":3})", B, "type", 3},
      {"type not a string", R"({"type":5,"id":3})", B, "type", 3},
      {"unknown type", R"({"type":"teleport","id":3})", B, "type", 3},
      {"negative id", R"({"type":"hello","id":-1})", B, "id", std::nullopt},
      {"string id", R"({"type":"hello","id":"7"})", B, "id", std::nullopt},
      {"fractional id", R"({"type":"hello","id":1.5})", B, "id", std::nullopt},
      {"camera missing", R"({"type":"render","id":7,"dataset":"foot"})", B, "camera", 7},
      {"camera not an object", render("", R"("camera":[1,2,3])"), B, "camera", 7},
      {"eye missing", render("", cam(R"("target":[0,0,0])")), B, "camera.eye", 7},
      {"eye of 2", render("", cam(R"("eye":[1,2],"target":[0,0,0])")), B, "camera.eye", 7},
      {"eye element a string", render("", cam(R"("eye":[1,"2",3],"target":[0,0,0])")), B, "camera.eye[1]", 7},
      {"eye 1e400", render("", cam(R"("eye":[1e400,0,0],"target":[0,0,0])")), B, "camera.eye[0]", 7},
      {"target -1e400", render("", cam(R"("eye":[1,0,0],"target":[0,0,-1e400])")), B, "camera.target[2]", 7},
      {"up null", render("", cam(R"("eye":[1,0,0],"target":[0,0,0],"up":null)")), B, "camera.up", 7},
      {"eye equal to target", render("", cam(R"("eye":[5,5,5],"target":[5,5,5])")), B, "camera", 7, "coincide"},
      {"up parallel to view", render("", cam(R"("eye":[0,0,10],"target":[0,0,0],"up":[0,0,2])")), B, "camera", 7},
      {"up zero", render("", cam(R"("eye":[0,1,10],"target":[0,0,0],"up":[0,0,0])")), B, "camera", 7, "zero"},
      {"vectors overflow", render("", cam(R"("eye":[1e308,0,0],"target":[-1e308,0,0])")), B, "camera", 7},
      {"fovy 0", render("", cam(R"("eye":[1,0,0],"target":[0,0,0],"fovy":0)")), B, "camera.fovy", 7},
      {"fovy 180", render("", cam(R"("eye":[1,0,0],"target":[0,0,0],"fovy":180)")), B, "camera.fovy", 7},
      {"projection fisheye", render("", cam(R"("eye":[1,0,0],"target":[0,0,0],"projection":"fisheye")")), B,
       "camera.projection", 7},
      {"orthographic without height",
       render("", cam(R"("eye":[1,0,0],"target":[0,0,0],"projection":"orthographic")")), B, "camera.height", 7},
      {"orthographic height 0",
       render("", cam(R"("eye":[1,0,0],"target":[0,0,0],"projection":"orthographic","height":0)")), B,
       "camera.height", 7},
      {"width 0", render(R"("width":0)"), B, "width", 7},
      {"height negative", render(R"("height":-3)"), B, "height", 7},
      {"width fractional", render(R"("width":800.5)"), B, "width", 7},
      {"width a string", render(R"("width":"800")"), B, "width", 7},
      {"width null", render(R"("width":null)"), B, "width", 7},
      {"width huge", render(R"("width":100000)"), ErrorCode::too_large, "width", 7},
      {"height 1e30", render(R"("height":1e30)"), ErrorCode::too_large, "height", 7},
      {"too many pixels", render(R"("width":8192,"height":8192)"), ErrorCode::too_large, "width", 7},
      {"dataset ../etc", R"({"type":"render","id":7,"dataset":"../etc",)" + kCam + "}", B, "dataset", 7},
      {"dataset a/b", R"({"type":"render","id":7,"dataset":"a/b",)" + kCam + "}", B, "dataset", 7},
      {"dataset a\\b", R"({"type":"render","id":7,"dataset":"a\\b",)" + kCam + "}", B, "dataset", 7},
      {"dataset control char", R"({"type":"render","id":7,"dataset":"a\u0001b",)" + kCam + "}", B, "dataset", 7},
      {"dataset empty", R"({"type":"render","id":7,"dataset":"",)" + kCam + "}", B, "dataset", 7},
      {"dataset a number", R"({"type":"render","id":7,"dataset":5,)" + kCam + "}", B, "dataset", 7},
      {"oversized message", render(R"("pad":")" + huge_pad + "\""), ErrorCode::too_large, "", std::nullopt},
      {"5 isosurfaces", render(R"("iso":[{"value":1},{"value":2},{"value":3},{"value":4},{"value":5}])"), B, "iso", 7},
      {"iso not an array", render(R"("iso":80)"), B, "iso", 7},
      {"iso element a number", render(R"("iso":[80])"), B, "iso[0]", 7},
      {"iso value missing", render(R"("iso":[{"color":[1,1,1]}])"), B, "iso[0].value", 7},
      {"iso value 1e400", render(R"("iso":[{"value":1},{"value":1e400}])"), B, "iso[1].value", 7},
      {"iso colour over 1", render(R"("iso":[{"value":1},{"value":2,"color":[1.5,0,0]}])"), B, "iso[1].color[0]", 7},
      {"iso opacity negative", render(R"("iso":[{"value":1,"opacity":-0.1}])"), B, "iso[0].opacity", 7},
      {"level 99", render(R"("level":99)"), B, "level", 7},
      {"level -1", render(R"("level":-1)"), B, "level", 7},
      {"level coarse", render(R"("level":"coarse")"), B, "level", 7},
      {"jpeg_quality negative", render(R"("jpeg_quality":-5)"), B, "jpeg_quality", 7},
      {"jpeg_quality 101", render(R"("jpeg_quality":101)"), B, "jpeg_quality", 7},
      {"degree 4", render(R"("degree":4)"), B, "degree", 7},
      {"degree 0", render(R"("degree":0)"), B, "degree", 7},
      {"quality best", render(R"("quality":"best")"), B, "quality", 7},
      {"roots newton", render(R"("roots":"newton")"), B, "roots", 7},
      {"precision half", render(R"("precision":"half")"), B, "precision", 7},
      {"culling yes", render(R"("culling":"yes")"), B, "culling", 7},
      {"lod_bias 0", render(R"("lod_bias":0)"), B, "lod_bias", 7},
      {"lod_pixels 0", render(R"("lod_pixels":0)"), B, "lod_pixels", 7, "(0, 64]"},
      {"lod_pixels negative", render(R"("lod_pixels":-0.5)"), B, "lod_pixels", 7, "(0, 64]"},
      {"lod_pixels over 64", render(R"("lod_pixels":64.5)"), B, "lod_pixels", 7, "(0, 64]"},
      {"lod_pixels 1e400", render(R"("lod_pixels":1e400)"), B, "lod_pixels", 7, "finite"},
      {"lod_pixels another word", render(R"("lod_pixels":"fast")"), B, "lod_pixels", 7, "\"fastest\""},
      {"lod_pixels Fastest", render(R"("lod_pixels":"Fastest")"), B, "lod_pixels", 7, "\"fastest\""},
      {"lod_pixels null", render(R"("lod_pixels":null)"), B, "lod_pixels", 7, "\"fastest\""},
      {"lod_pixels true", render(R"("lod_pixels":true)"), B, "lod_pixels", 7, "\"fastest\""},
      {"lod_pixels an array", render(R"("lod_pixels":[0.5])"), B, "lod_pixels", 7, "\"fastest\""},
      {"march_step 17", render(R"("march_step":17)"), B, "march_step", 7},
      {"march_step under 1/64 voxel", render(R"("march_step":0.001)"), ErrorCode::too_large, "march_step", 7},
      {"depth output over WebSocket", render(R"("output":"depth")"), B, "output", 7},
      {"pick without x", R"({"type":"pick","id":8,"y":3})", B, "x", 8},
      {"pick x negative", R"({"type":"pick","id":8,"x":-1,"y":3})", B, "x", 8},
      {"pick y huge", R"({"type":"pick","id":8,"x":1,"y":1e9})", B, "y", 8},
  };
  for (const auto& c : table) {
    SCOPED_TRACE(c.name);
    const ProtocolError e = parse_error_of(c.text);
    EXPECT_EQ(to_string(e.code), to_string(c.code));
    EXPECT_EQ(e.field, c.field);
    EXPECT_EQ(e.id, c.id);
    EXPECT_FALSE(std::string(e.what()).empty());
    EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
  }
}

TEST(ProtoParse, MinimalRenderTakesTheDefaults) {
  const ClientMessage m = parse_client_message(R"({"type":"render","dataset":"foot",)" + kCam + "}", {});
  ASSERT_EQ(m.type, MessageType::render);
  const RenderRequest& r = m.render;
  EXPECT_EQ(m.id, 0);
  EXPECT_EQ(r.id, 0);
  EXPECT_EQ(r.dataset, "foot");
  const iso::Camera& c = r.frame.camera;
  EXPECT_EQ(c.eye.x, 100);
  EXPECT_EQ(c.target.z, 0);
  EXPECT_EQ(c.up.x, 0);
  EXPECT_EQ(c.up.y, 0);
  EXPECT_EQ(c.up.z, 1);
  EXPECT_EQ(c.fovy_deg, 40);
  EXPECT_FALSE(c.orthographic);
  EXPECT_EQ(c.width, 800);
  EXPECT_EQ(c.height, 600);
  EXPECT_EQ(r.quality, Quality::still);
  EXPECT_EQ(r.jpeg_quality, 90);
  EXPECT_EQ(r.frame.level, iso::kAutoLevel);
  EXPECT_EQ(r.degree, 3);
  EXPECT_EQ(r.frame.roots, iso::RootMethod::bernstein);
  EXPECT_EQ(r.frame.precision, iso::Precision::f32);
  EXPECT_TRUE(r.frame.culling);
  EXPECT_EQ(r.frame.lod_bias, 1.0);
  EXPECT_EQ(r.frame.lod_pixels, 0.5);
  EXPECT_EQ(r.frame.lod_pixels, iso::kDefaultLodPixels);
  EXPECT_EQ(r.frame.march_step_voxels, 0.25);
  EXPECT_TRUE(r.frame.isos.empty());
  EXPECT_EQ(r.output, Output::jpeg);
}

TEST(ProtoParse, ConventionsExampleIsReadExactly) {
  const std::string text =
      R"({"type":"render","id":7,"dataset":"foot","camera":{"eye":[1,2,3],"target":[4,5,6],"up":[0,1,0],"fovy":30},
          "iso":[{"value":80,"color":[0.9,0.8,0.7],"opacity":0.5},{"value":120}],"width":640,"height":480.0,
          "quality":"interactive","jpeg_quality":75,"level":2,"degree":2,"roots":"march","march_step":0.5,
          "precision":"double","culling":false,"lod_bias":2.5,"future_field":{"anything":[1]}})";
  const ClientMessage m = parse_client_message(text, {});
  const RenderRequest& r = m.render;
  EXPECT_EQ(m.id, 7);
  EXPECT_EQ(r.id, 7);
  EXPECT_EQ(r.frame.camera.eye.y, 2);
  EXPECT_EQ(r.frame.camera.target.z, 6);
  EXPECT_EQ(r.frame.camera.up.y, 1);
  EXPECT_EQ(r.frame.camera.fovy_deg, 30);
  EXPECT_EQ(r.frame.camera.width, 640);
  EXPECT_EQ(r.frame.camera.height, 480);
  ASSERT_EQ(r.frame.isos.size(), 2u);
  EXPECT_EQ(r.frame.isos[0].value, 80);
  EXPECT_EQ(r.frame.isos[0].color[1], 0.8);
  EXPECT_EQ(r.frame.isos[0].opacity, 0.5);
  EXPECT_EQ(r.frame.isos[1].value, 120);
  EXPECT_EQ(r.frame.isos[1].color[0], 0.9);  // default colour
  EXPECT_EQ(r.frame.isos[1].color[2], 0.9);
  EXPECT_EQ(r.frame.isos[1].opacity, 1.0);   // default opacity
  EXPECT_EQ(r.quality, Quality::interactive);
  EXPECT_EQ(r.jpeg_quality, 75);
  EXPECT_EQ(r.frame.level, 2);
  EXPECT_EQ(r.degree, 2);
  EXPECT_EQ(r.frame.roots, iso::RootMethod::march);
  EXPECT_EQ(r.frame.march_step_voxels, 0.5);
  EXPECT_EQ(r.frame.precision, iso::Precision::f64);
  EXPECT_FALSE(r.frame.culling);
  EXPECT_EQ(r.frame.lod_bias, 2.5);
}

TEST(ProtoParse, LodPixelsTakesABudgetInPixelsOrFastest) {
  auto lod_pixels = [](const std::string& value) {
    return parse_client_message(render(R"("lod_pixels":)" + value), {}).render.frame.lod_pixels;
  };
  EXPECT_EQ(lod_pixels("2"), 2.0);
  EXPECT_EQ(lod_pixels("0.125"), 0.125);
  EXPECT_EQ(lod_pixels("64"), 64.0);      // the largest finite budget (iso::kMaxLodPixels)
  EXPECT_EQ(lod_pixels("1e-6"), 1e-6);    // any positive budget
  EXPECT_EQ(lod_pixels(R"("fastest")"), HUGE_VAL);
  // Over HTTP the same, and the level is left alone (a fixed level ignores the budget, the renderer checks it).
  const RenderRequest h = parse_render_body(R"({"dataset":"foot","level":0,"lod_pixels":"fastest",)" + kCam + "}", {});
  EXPECT_EQ(h.frame.lod_pixels, HUGE_VAL);
  EXPECT_EQ(h.frame.level, 0);
  const RenderRequest a = parse_render_body(R"({"dataset":"foot","lod_pixels":3,)" + kCam + "}", {});
  EXPECT_EQ(a.frame.lod_pixels, 3.0);
  EXPECT_EQ(a.frame.level, iso::kAutoLevel);
}

TEST(ProtoParse, OrthographicCameraAndLimitsBoundaries) {
  const RenderRequest r =
      parse_client_message(render(R"("width":8192,"height":2048,"level":15)",
                                  cam(R"("eye":[1,0,0],"target":[0,0,0],"projection":"orthographic","height":12.5)")),
                           {})
          .render;
  EXPECT_TRUE(r.frame.camera.orthographic);
  EXPECT_EQ(r.frame.camera.ortho_height, 12.5);
  EXPECT_EQ(r.frame.camera.width, 8192);  // 8192 x 2048 = 16 MiP: exactly at both limits
  EXPECT_EQ(r.frame.level, 15);
  EXPECT_EQ(parse_client_message(render(R"("level":"auto")"), {}).render.frame.level, iso::kAutoLevel);

  // A message of exactly max_message_bytes passes the size check; one byte more does not.
  Limits small;
  small.max_message_bytes = 300;
  std::string text = render(R"("pad":")");
  text += std::string(small.max_message_bytes - text.size() - 2, 'x') + "\"}";
  ASSERT_EQ(text.size(), small.max_message_bytes);
  EXPECT_NO_THROW(parse_client_message(text, small));
  text.insert(text.size() - 2, "x");
  EXPECT_EQ(parse_error_of(text, small).code, ErrorCode::too_large);

  // Limits come from the argument, not from the defaults.
  Limits two;
  two.max_isosurfaces = 2;
  EXPECT_EQ(parse_error_of(render(R"("iso":[{"value":1},{"value":2},{"value":3}])"), two).field, "iso");
  EXPECT_NO_THROW(parse_client_message(render(R"("iso":[{"value":1},{"value":2}])"), two));
}

TEST(ProtoParse, OtherMessageTypes) {
  EXPECT_EQ(parse_client_message(R"({"type":"hello","id":1,"client":"x"})", {}).type, MessageType::hello);
  EXPECT_EQ(parse_client_message(R"({"type":"datasets","id":2})", {}).type, MessageType::datasets);
  EXPECT_EQ(parse_client_message(R"({"type":"stats","id":3})", {}).id, 3);
  EXPECT_EQ(parse_client_message(R"({"type":"cancel"})", {}).type, MessageType::cancel);
  const ClientMessage p = parse_client_message(R"({"type":"pick","id":9,"x":400,"y":300.0})", {});
  EXPECT_EQ(p.type, MessageType::pick);
  EXPECT_EQ(p.pick.id, 9);
  EXPECT_EQ(p.pick.x, 400);
  EXPECT_EQ(p.pick.y, 300);
  // Over the WebSocket the dataset may be left out: the session's default.
  EXPECT_EQ(parse_client_message(R"({"type":"render",)" + kCam + "}", {}).render.dataset, "");
}

TEST(ProtoParse, HttpBodies) {
  const RenderRequest r = parse_render_body(R"({"dataset":"foot","output":"depth","id":4,)" + kCam + "}", {});
  EXPECT_EQ(r.output, Output::depth);
  EXPECT_EQ(r.id, 4);
  EXPECT_NO_THROW(parse_render_body(R"({"type":"render","dataset":"foot",)" + kCam + "}", {}));

  auto http_error = [](auto&& fn) {
    try {
      fn();
    } catch (const ProtocolError& e) {
      return e;
    }
    ADD_FAILURE() << "no error";
    return ProtocolError(ErrorCode::internal, "<none>", "");
  };
  EXPECT_EQ(http_error([] { parse_render_body("{" + kCam + "}", {}); }).field, "dataset");
  EXPECT_EQ(http_error([] { parse_render_body(R"({"type":"pick","dataset":"foot",)" + kCam + "}", {}); }).field,
            "type");
  EXPECT_EQ(http_error([] { parse_render_body(R"({"dataset":"foot","output":"png",)" + kCam + "}", {}); }).field,
            "output");
  EXPECT_EQ(http_error([] { parse_render_body("{]", {}); }).code, ErrorCode::bad_json);

  const HttpPick p = parse_pick_body(R"({"dataset":"foot","width":64,"height":32,"x":63,"y":31,)" + kCam + "}", {});
  EXPECT_EQ(p.x, 63);
  EXPECT_EQ(p.y, 31);
  EXPECT_EQ(p.render.frame.camera.width, 64);
  EXPECT_EQ(http_error([] { parse_pick_body(R"({"dataset":"foot","width":64,"x":64,"y":0,)" + kCam + "}", {}); }).field,
            "x");
  EXPECT_EQ(http_error([] { parse_pick_body(R"({"dataset":"foot","height":32,"x":0,"y":32,)" + kCam + "}", {}); }).field,
            "y");
  EXPECT_EQ(http_error([] { parse_pick_body(R"({"dataset":"foot","x":0,)" + kCam + "}", {}); }).field, "y");
}

TEST(ProtoParse, AcceptedNamesOfTheRendererEnums) {
  EXPECT_EQ(parse_client_message(render(R"("precision":"f64")"), {}).render.frame.precision, iso::Precision::f64);
  EXPECT_EQ(parse_client_message(render(R"("roots":"sturm")"), {}).render.frame.roots, iso::RootMethod::sturm);
}

// ---- Looking inside (protocol.md "Looking inside"): clip planes, crop box, inside side, colouring ----

TEST(ProtoParseLookInside, BadValuesNameTheirField) {
  const auto B = ErrorCode::bad_request;
  const std::string plane = R"({"normal":[1,0,0],"offset":1})";
  const std::string seven = "[" + plane + "," + plane + "," + plane + "," + plane + "," + plane + "," + plane + "," +
                            plane + "]";
  const std::vector<Bad> table = {
      {"clip not an array", render(R"("clip":{"axis":"x","position":1})"), B, "clip", 7},
      {"clip of 7 planes", render(R"("clip":)" + seven), B, "clip", 7, "at most 6"},
      {"clip element a number", render(R"("clip":[5])"), B, "clip[0]", 7},
      {"clip empty object", render(R"("clip":[{}])"), B, "clip[0].normal", 7, "required"},
      {"normal without offset", render(R"("clip":[{"normal":[0,0,1]}])"), B, "clip[0].offset", 7},
      {"offset without normal", render(R"("clip":[{"offset":3}])"), B, "clip[0].normal", 7},
      {"normal element a string", render(R"("clip":[)" + plane + R"(,{"normal":[0,"1",0],"offset":0}])"), B,
       "clip[1].normal[1]", 7, "must be a number"},
      {"normal element 1e400", render(R"("clip":[)" + plane + "," + plane + R"(,{"normal":[0,1e400,0],"offset":0}])"),
       B, "clip[2].normal[1]", 7, "finite"},
      {"normal of 2", render(R"("clip":[{"normal":[0,1],"offset":0}])"), B, "clip[0].normal", 7},
      {"zero normal", render(R"("clip":[{"normal":[0,0,0],"offset":0}])"), B, "clip[0].normal", 7, "zero"},
      {"tiny normal", render(R"("clip":[{"normal":[1e-13,0,0],"offset":0}])"), B, "clip[0].normal", 7, "zero"},
      {"normal overflows", render(R"("clip":[{"normal":[1.7e308,1.7e308,0],"offset":0}])"), B, "clip[0].normal", 7,
       "too large"},
      {"offset a string", render(R"("clip":[{"normal":[0,0,1],"offset":"3"}])"), B, "clip[0].offset", 7},
      {"offset null", render(R"("clip":[{"normal":[0,0,1],"offset":null}])"), B, "clip[0].offset", 7},
      {"misspelt offset", render(R"("clip":[{"normal":[0,0,1],"ofset":3}])"), B, "clip[0].ofset", 7, "not a field"},
      {"misspelt key beside a full plane", render(R"("clip":[{"normal":[0,0,1],"offset":3,"capp":false}])"), B,
       "clip[0].capp", 7, "not a field"},
      {"both forms", render(R"("clip":[{"normal":[0,0,1],"offset":3,"axis":"x","position":1}])"), B, "clip[0].axis",
       7, "cannot be combined"},
      {"position beside a normal", render(R"("clip":[{"normal":[0,0,1],"position":1}])"), B, "clip[0].position", 7,
       "cannot be combined"},
      {"axis without position", render(R"("clip":[{"axis":"y"}])"), B, "clip[0].position", 7},
      {"position without axis", render(R"("clip":[{"position":2}])"), B, "clip[0].axis", 7},
      {"unknown axis", render(R"("clip":[{"axis":"w","position":2}])"), B, "clip[0].axis", 7, "unknown axis"},
      {"axis +x", render(R"("clip":[{"axis":"+x","position":2}])"), B, "clip[0].axis", 7, "unknown axis"},
      {"axis upper case", render(R"("clip":[{"axis":"X","position":2}])"), B, "clip[0].axis", 7},
      {"axis a number", render(R"("clip":[{"axis":0,"position":2}])"), B, "clip[0].axis", 7, "string"},
      {"position 1e400", render(R"("clip":[{"axis":"z","position":1e400}])"), B, "clip[0].position", 7},
      {"cap a string", render(R"("clip":[{"axis":"z","position":1,"cap":"no"}])"), B, "clip[0].cap", 7},
      {"crop an array", render(R"("crop":[0,0,0,1,1,1])"), B, "crop", 7},
      {"crop without max", render(R"("crop":{"min":[0,0,0]})"), B, "crop.max", 7},
      {"crop without min", render(R"("crop":{"max":[1,1,1]})"), B, "crop.min", 7},
      {"crop min of 2", render(R"("crop":{"min":[0,0],"max":[1,1,1]})"), B, "crop.min", 7},
      {"crop max element NaN-ish", render(R"("crop":{"min":[0,0,0],"max":[1,-1e400,1]})"), B, "crop.max[1]", 7},
      {"crop max below min", render(R"("crop":{"min":[0,5,0],"max":[1,4,1]})"), B, "crop.max[1]", 7, "at least"},
      {"crop misspelt key", render(R"("crop":{"min":[0,0,0],"max":[1,1,1],"mx":[2,2,2]})"), B, "crop.mx", 7},
      {"crop cap a number", render(R"("crop":{"min":[0,0,0],"max":[1,1,1],"cap":1})"), B, "crop.cap", 7},
      {"inside sideways", render(R"("inside":"sideways")"), B, "inside", 7, "above"},
      {"inside a bool", render(R"("inside":true)"), B, "inside", 7},
      {"color_by normal", render(R"("color_by":"normal")"), B, "color_by", 7, "mean_curvature"},
      {"color_by null", render(R"("color_by":null)"), B, "color_by", 7},
      {"curvature at degree 1", render(R"("degree":1,"color_by":"mean_curvature")"), B, "color_by", 7, "tri-linear"},
      {"Gaussian curvature at degree 1", render(R"("color_by":"gaussian_curvature","degree":1)"), B, "color_by", 7,
       "degree 2 or 3"},
      {"colormap jet", render(R"("colormap":"jet")"), B, "colormap", 7, "viridis"},
      {"color_range of 1", render(R"("color_range":[1])"), B, "color_range", 7},
      {"color_range an object", render(R"("color_range":{"lo":0,"hi":1})"), B, "color_range", 7},
      {"color_range low a string", render(R"("color_range":["0",1])"), B, "color_range[0]", 7},
      {"color_range high 1e400", render(R"("color_range":[0,1e400])"), B, "color_range[1]", 7},
      {"color_range equal ends", render(R"("color_range":[2,2])"), B, "color_range[1]", 7, "greater"},
      {"color_range reversed", render(R"("color_range":[3,2])"), B, "color_range[1]", 7, "greater"},
      {"second_dataset a path", render(R"("second_dataset":"../dose")"), B, "second_dataset", 7, "1..64 characters"},
      {"second_dataset empty", render(R"("second_dataset":"")"), B, "second_dataset", 7, "1..64 characters"},
      {"second_dataset a number", render(R"("second_dataset":3)"), B, "second_dataset", 7, "string"},
      {"second_dataset null", render(R"("second_dataset":null)"), B, "second_dataset", 7, "string"},
      {"color_by second_dataset without one", render(R"("color_by":"second_dataset")"), B, "second_dataset", 7,
       "is required with color_by"},
  };
  for (const auto& c : table) {
    SCOPED_TRACE(c.name);
    const ProtocolError e = parse_error_of(c.text);
    EXPECT_EQ(to_string(e.code), to_string(c.code));
    EXPECT_EQ(e.field, c.field);
    EXPECT_EQ(e.id, c.id);
    // The message starts with the field's path, as every parse error's does (a number beyond the double range
    // is refused by the JSON reader's path tracker: "clip[2].normal[1] is not a finite number").
    EXPECT_EQ(std::string(e.what()).rfind(c.field, 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what();
  }
}

TEST(ProtoParseLookInside, AbsentFieldsKeepTheRenderersDefaults) {
  const iso::FrameRequest f = parse_client_message(render(), {}).render.frame;
  const iso::FrameRequest d;
  EXPECT_TRUE(f.clip.empty());
  EXPECT_FALSE(f.crop.enabled);
  EXPECT_EQ(f.inside, iso::Inside::above);
  EXPECT_EQ(f.color.by, iso::ColorBy::fixed);
  EXPECT_EQ(f.color.map, d.color.map);
  EXPECT_TRUE(f.color.auto_range);
}

TEST(ProtoParseLookInside, PlaneAndAxisFormsGiveThePlaneConvention) {
  const RenderRequest r = parse_client_message(
      render(R"("clip":[{"normal":[0,3,4],"offset":-2.5},{"axis":"x","position":10},)"
             R"({"axis":"-y","position":4,"cap":false},{"axis":"z","position":-1},{"axis":"-z","position":0}])"),
      {}).render;
  const auto& c = r.frame.clip;
  ASSERT_EQ(c.size(), 5u);
  // Normals are passed as given (the renderer normalises); offsets are distances along the unit normal.
  EXPECT_EQ(c[0].normal, (std::array<double, 3>{0, 3, 4}));
  EXPECT_EQ(c[0].offset, -2.5);
  EXPECT_TRUE(c[0].cap);
  // "x" = 10 keeps x ≤ 10: normal +x, offset 10.
  EXPECT_EQ(c[1].normal, (std::array<double, 3>{1, 0, 0}));
  EXPECT_EQ(c[1].offset, 10);
  // "-y" = 4 keeps y ≥ 4: normal −y, offset −4 (−y ≤ −4).
  EXPECT_EQ(c[2].normal, (std::array<double, 3>{0, -1, 0}));
  EXPECT_EQ(c[2].offset, -4);
  EXPECT_FALSE(c[2].cap);
  EXPECT_EQ(c[3].normal, (std::array<double, 3>{0, 0, 1}));
  EXPECT_EQ(c[3].offset, -1);
  EXPECT_EQ(c[4].normal, (std::array<double, 3>{0, 0, -1}));
  EXPECT_EQ(c[4].offset, 0);  // −0: the plane z = 0 keeping z ≥ 0
  // Six planes are allowed.
  const std::string p = R"({"axis":"x","position":1})";
  EXPECT_EQ(parse_client_message(render(R"("clip":[)" + p + "," + p + "," + p + "," + p + "," + p + "," + p + "]"), {})
                .render.frame.clip.size(),
            6u);
  EXPECT_TRUE(parse_client_message(render(R"("clip":[])"), {}).render.frame.clip.empty());
}

TEST(ProtoParseLookInside, CropInsideAndColouring) {
  const RenderRequest r = parse_client_message(
      render(R"("crop":{"min":[1,2,3],"max":[4,2,6],"cap":false},"inside":"below","degree":2,)"
             R"("color_by":"mean_curvature","color_range":[-0.5,0.25])"),
      {}).render;
  const iso::FrameRequest& f = r.frame;
  EXPECT_TRUE(f.crop.enabled);
  EXPECT_EQ(f.crop.lo, (std::array<double, 3>{1, 2, 3}));
  EXPECT_EQ(f.crop.hi, (std::array<double, 3>{4, 2, 6}));  // min = max on an axis: a slab of zero width is allowed
  EXPECT_FALSE(f.crop.cap);
  EXPECT_EQ(f.inside, iso::Inside::below);
  EXPECT_EQ(f.color.by, iso::ColorBy::mean_curvature);
  EXPECT_EQ(f.color.map, iso::Colormap::coolwarm);  // curvature's default map
  EXPECT_FALSE(f.color.auto_range);
  EXPECT_EQ(f.color.lo, -0.5);
  EXPECT_EQ(f.color.hi, 0.25);

  const iso::FrameRequest v =
      parse_client_message(render(R"("crop":{"min":[0,0,0],"max":[1,1,1]},"color_by":"value","colormap":"gray")"), {})
          .render.frame;
  EXPECT_TRUE(v.crop.cap);  // caps by default
  EXPECT_EQ(v.color.by, iso::ColorBy::value);
  EXPECT_EQ(v.color.map, iso::Colormap::grey);  // "gray" is "grey"
  EXPECT_TRUE(v.color.auto_range);
  EXPECT_EQ(parse_client_message(render(R"("color_by":"value")"), {}).render.frame.color.map, iso::Colormap::viridis);
  EXPECT_EQ(parse_client_message(render(R"("color_by":"gaussian_curvature","colormap":"viridis")"), {})
                .render.frame.color.map,
            iso::Colormap::viridis);  // a named map wins over the default
  // Curvature is fine at degree 2 and 3 (3 is the default).
  EXPECT_NO_THROW(parse_client_message(render(R"("color_by":"gaussian_curvature")"), {}));
}

TEST(ProtoParseLookInside, SecondDatasetIsANameWithAnyColouring) {
  EXPECT_TRUE(parse_client_message(render(), {}).render.second_dataset.empty());
  const RenderRequest r =
      parse_client_message(render(R"("second_dataset":"dose_1.v2","color_by":"second_dataset")"), {}).render;
  EXPECT_EQ(r.second_dataset, "dose_1.v2");
  EXPECT_EQ(r.frame.color.by, iso::ColorBy::second_dataset);
  EXPECT_EQ(r.frame.color.map, iso::Colormap::viridis);  // a field's default map, as for value
  EXPECT_TRUE(r.frame.color.auto_range);
  EXPECT_FALSE(r.frame.second_tree);  // the server resolves the name; the parser has no registry
  // Any colouring may name one (picks then report its value), and no colouring.
  EXPECT_EQ(parse_client_message(render(R"("second_dataset":"pet","color_by":"value")"), {}).render.second_dataset,
            "pet");
  EXPECT_EQ(parse_client_message(render(R"("second_dataset":"pet")"), {}).render.second_dataset, "pet");
  // The HTTP bodies take it too, render and pick.
  EXPECT_EQ(parse_render_body(R"({"dataset":"ct",)" + kCam + R"(,"second_dataset":"pet"})", {}).second_dataset, "pet");
  EXPECT_EQ(parse_pick_body(R"({"dataset":"ct",)" + kCam + R"(,"second_dataset":"pet","x":1,"y":2})", {})
                .render.second_dataset,
            "pet");
  try {
    parse_pick_body(R"({"id":5,"dataset":"ct",)" + kCam + R"(,"color_by":"second_dataset","x":1,"y":2})", {});
    ADD_FAILURE() << "color_by second_dataset without second_dataset was accepted";
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.field, "second_dataset");
    EXPECT_EQ(e.id, 5);
  }
}

TEST(ProtoParseLookInside, HttpBodiesShareTheFields) {
  const std::string body = R"({"dataset":"foot",)" + kCam + R"(,"clip":[{"axis":"-x","position":3}],"x":1,"y":2})";
  const HttpPick p = parse_pick_body(body, {});
  ASSERT_EQ(p.render.frame.clip.size(), 1u);
  EXPECT_EQ(p.render.frame.clip[0].offset, -3);
  EXPECT_EQ(parse_render_body(R"({"dataset":"foot",)" + kCam + R"(,"inside":"below"})", {}).frame.inside,
            iso::Inside::below);
  try {
    parse_render_body(R"({"id":4,"dataset":"foot",)" + kCam + R"(,"clip":[{"normal":[0,0,0],"offset":1}]})", {});
    ADD_FAILURE() << "a zero normal was accepted";
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.field, "clip[0].normal");
    EXPECT_EQ(e.id, 4);
  }
  try {
    parse_pick_body(R"({"dataset":"foot",)" + kCam + R"(,"crop":{"min":[0,0,9],"max":[1,1,1]},"x":1,"y":2})", {});
    ADD_FAILURE() << "an inverted crop box was accepted";
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.field, "crop.max[2]");
  }
}

TEST(ProtoParseLookInside, RendererValidationMessagesMapToTheirField) {
  EXPECT_EQ(validation_field("level 9 is outside 0..3"), "level");
  EXPECT_EQ(validation_field("clip[3]: normal must not be the zero vector"), "clip[3]");
  EXPECT_EQ(validation_field("clip: at most 6 planes, not 7"), "clip");
  EXPECT_EQ(validation_field("crop: min must not exceed max on the y axis"), "crop");
  EXPECT_EQ(validation_field("color_by mean_curvature needs a degree 2 or 3 field: ..."), "color_by");
  EXPECT_EQ(validation_field("color range must be two finite numbers, low < high"), "color_range");
  EXPECT_EQ(validation_field("second_dataset: its grid 40x40x40 is not the dataset's 41x41x41 ..."), "second_dataset");
  EXPECT_EQ(validation_field("second_dataset: its spacing differs from the dataset's on the y axis ..."),
            "second_dataset");
  // The renderer's refusal of the colouring without a tree names the colouring (the parser names second_dataset
  // first, so a client sees this one only through a caller that skipped the parser).
  EXPECT_EQ(validation_field("color_by second_dataset needs a second dataset (second_dataset)"), "color_by");
  EXPECT_EQ(validation_field("camera eye and target coincide"), "");
  EXPECT_EQ(validation_field("clipping"), "");
}
