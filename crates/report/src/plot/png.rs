//! SVG to PNG with resvg, using a bundled copy of DejaVu Sans so that text renders the
//! same on every machine, including one with no fonts installed.

use resvg::{tiny_skia, usvg};
use std::sync::{Arc, OnceLock};

/// DejaVu Sans Book (Bitstream Vera licence, see `fonts/DejaVuSans-LICENSE.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// PNG pixels per SVG pixel: figures are drawn at 2× for print and high-DPI screens.
pub const PNG_SCALE: f32 = 2.0;

fn fonts() -> Arc<usvg::fontdb::Database> {
    static FONTS: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_font_data(DEJAVU_SANS.to_vec());
            // Whatever family a figure names, the bundled font is what there is.
            db.set_sans_serif_family(super::svg::FONT_FAMILY);
            Arc::new(db)
        })
        .clone()
}

/// Rasterises `svg` at [`PNG_SCALE`]; an error names what resvg rejected.
pub fn render(svg: &str) -> Result<Vec<u8>, String> {
    rasterise(svg, PNG_SCALE)?
        .encode_png()
        .map_err(|e| format!("PNG encoding failed: {e}"))
}

/// The most pixels a figure is rasterised to: 64 M (256 MiB of RGBA).
pub const MAX_PIXELS: u64 = 64_000_000;

/// Rasterises `svg` at `scale` pixels per SVG pixel into premultiplied RGBA (what the
/// Python package hands Gymnasium's `rgb_array` render mode).
pub fn rasterise(svg: &str, scale: f32) -> Result<tiny_skia::Pixmap, String> {
    let options = usvg::Options {
        font_family: super::svg::FONT_FAMILY.into(),
        fontdb: fonts(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| format!("invalid SVG: {e}"))?;
    let size = tree
        .size()
        .to_int_size()
        .scale_by(scale)
        .ok_or("empty SVG")?;
    // A 10 km site drawn at its natural scale asked for a pixmap of many GiB, and the
    // allocation aborted the process (the Python interpreter with it).
    let pixels = size.width() as u64 * size.height() as u64;
    if pixels > MAX_PIXELS {
        return Err(format!(
            "a {} x {} pixel image (at scale {scale}) is too large to render, at most {} M pixels: lower the scale",
            size.width(),
            size.height(),
            MAX_PIXELS / 1_000_000
        ));
    }
    let mut pixmap =
        tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("SVG too large to render")?;
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap)
}
