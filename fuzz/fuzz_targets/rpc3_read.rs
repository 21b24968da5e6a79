//! Fuzzes the RPC III reader: any bytes give Ok or Err, never a panic, an abort or an
//! allocation beyond the input's size; whatever is accepted and can be written again
//! reads back to the same samples.
#![no_main]

use libfuzzer_sys::fuzz_target;
use twr_formats::rpc3::{encode_rpc3, parse_rpc3};

fuzz_target!(|data: &[u8]| {
    let Ok(file) = parse_rpc3(data, "fuzz") else {
        return;
    };
    let bytes_per = file.data_type().bytes();
    assert!(file.len() * file.n_channels() * bytes_per <= data.len());
    let _ = file.to_signals();
    if let Ok(again) = encode_rpc3(&file) {
        let back = parse_rpc3(&again, "fuzz re-encoded").expect("a file we wrote must read");
        assert_eq!(back.data, file.data);
        assert_eq!(back.channels, file.channels);
        assert_eq!(back.extra, file.extra);
    }
});
