//! PNG encoding and decoding of the three observation kinds: RGB8 colour, 16-bit depth in
//! millimetres (0 = invalid) and 16-bit semantic object ids (0 = none).

use std::io::Cursor;

/// A decoded image: `channels` interleaved samples per pixel, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    pub data: Vec<T>,
}

impl<T: Copy> Image<T> {
    pub fn get(&self, x: u32, y: u32) -> T {
        self.data[((y * self.width + x) * self.channels) as usize]
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("undecodable PNG ({0})")]
    Undecodable(String),
    #[error("PNG is {got_w}x{got_h} {got_kind}, expected {want_w}x{want_h} {want_kind}")]
    Shape { got_w: u32, got_h: u32, got_kind: String, want_w: u32, want_h: u32, want_kind: &'static str },
}

fn decode_raw(bytes: &[u8]) -> Result<(png::OutputInfo, Vec<u8>), ImageError> {
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(|e| ImageError::Undecodable(e.to_string()))?;
    let size = reader.output_buffer_size().ok_or_else(|| ImageError::Undecodable("image too large".into()))?;
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf).map_err(|e| ImageError::Undecodable(e.to_string()))?;
    buf.truncate(info.buffer_size());
    Ok((info, buf))
}

fn kind(info: &png::OutputInfo) -> String {
    format!("{:?}/{}-bit", info.color_type, info.bit_depth as u8)
}

/// The decoded image must have this colour type, bit depth and size.
fn check_shape(
    info: &png::OutputInfo,
    color: png::ColorType,
    depth: png::BitDepth,
    w: u32,
    h: u32,
    want_kind: &'static str,
) -> Result<(), ImageError> {
    if info.color_type == color && info.bit_depth == depth && info.width == w && info.height == h {
        return Ok(());
    }
    Err(ImageError::Shape { got_w: info.width, got_h: info.height, got_kind: kind(info), want_w: w, want_h: h, want_kind })
}

/// Decodes an 8-bit RGB PNG of exactly `w` x `h`.
pub fn decode_rgb8(bytes: &[u8], w: u32, h: u32) -> Result<Image<u8>, ImageError> {
    let (info, buf) = decode_raw(bytes)?;
    check_shape(&info, png::ColorType::Rgb, png::BitDepth::Eight, w, h, "Rgb/8-bit")?;
    Ok(Image { width: w, height: h, channels: 3, data: buf })
}

/// Decodes a 16-bit grayscale PNG of exactly `w` x `h` (depth in mm, or semantic ids).
pub fn decode_gray16(bytes: &[u8], w: u32, h: u32) -> Result<Image<u16>, ImageError> {
    let (info, buf) = decode_raw(bytes)?;
    check_shape(&info, png::ColorType::Grayscale, png::BitDepth::Sixteen, w, h, "Grayscale/16-bit")?;
    let data = buf.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
    Ok(Image { width: w, height: h, channels: 1, data })
}

fn encode(w: u32, h: u32, color: png::ColorType, depth: png::BitDepth, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_compression(png::Compression::Fast);
        // The Up filter keeps decoding cheap (no Paeth prediction) at a small cost in size; the
        // dataset decodes every observation at least once.
        enc.set_filter(png::Filter::Up);
        // Encoding into a Vec cannot fail for well-formed sizes; sizes are checked by callers.
        if let Ok(mut writer) = enc.write_header() {
            let _ = writer.write_image_data(data);
        }
    }
    out
}

/// Encodes RGB8 (`data.len() == 3*w*h`).
pub fn encode_rgb8(w: u32, h: u32, data: &[u8]) -> Vec<u8> {
    assert_eq!(data.len(), (3 * w * h) as usize, "rgb buffer size");
    encode(w, h, png::ColorType::Rgb, png::BitDepth::Eight, data)
}

/// Encodes 16-bit grayscale (`data.len() == w*h`).
pub fn encode_gray16(w: u32, h: u32, data: &[u16]) -> Vec<u8> {
    assert_eq!(data.len(), (w * h) as usize, "gray16 buffer size");
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    encode(w, h, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let rgb: Vec<u8> = (0..3 * 5 * 4).map(|i| (i * 7 % 256) as u8).collect();
        let img = decode_rgb8(&encode_rgb8(5, 4, &rgb), 5, 4).unwrap();
        assert_eq!(img.data, rgb);
        let depth: Vec<u16> = (0..20).map(|i| i * 3001).collect();
        let img = decode_gray16(&encode_gray16(5, 4, &depth), 5, 4).unwrap();
        assert_eq!(img.data, depth);
        assert_eq!(img.get(1, 1), depth[6]);
    }

    #[test]
    fn wrong_size_kind_and_garbage_are_errors() {
        let depth = encode_gray16(5, 4, &[0; 20]);
        assert!(matches!(decode_gray16(&depth, 4, 4), Err(ImageError::Shape { .. })));
        assert!(matches!(decode_rgb8(&depth, 5, 4), Err(ImageError::Shape { .. })));
        assert!(matches!(decode_gray16(b"not a png", 5, 4), Err(ImageError::Undecodable(_))));
        assert!(matches!(decode_gray16(&depth[..depth.len() - 12], 5, 4), Err(ImageError::Undecodable(_))));
    }
}
