function out = lpvsid_call(args)
%LPVSID_CALL Run the lpvsid binary with the arguments ARGS (a cell array
%   of char rows) and return what it printed on standard output.
%
%   The binary is $LPVSID_BIN, else `lpvsid` on the PATH. A non-zero exit
%   status becomes a MATLAB error (identifier lpvsid:cli) carrying the
%   binary's one-line message; lines starting "warning" on its standard
%   error become MATLAB warnings. Needs a POSIX shell (Linux, macOS).
bin = getenv('LPVSID_BIN');
if isempty(bin)
  [status, where] = system('command -v lpvsid');
  if status ~= 0 || isempty(strtrim(where))
    error('lpvsid:binary', ['lpvsid: the lpvsid binary is not on the PATH: install it ' ...
      '(cargo install --path . in the repository) or set LPVSID_BIN to its path']);
  end
  bin = strtrim(where);
end
if exist(bin, 'file') ~= 2
  error('lpvsid:binary', 'lpvsid: LPVSID_BIN names %s, which is not a file', bin);
end
err = [tempname() '.stderr'];
cmd = lpvsid_quote(bin);
for i = 1:numel(args)
  cmd = [cmd ' ' lpvsid_quote(args{i})]; %#ok<AGROW>
end
[status, out] = system([cmd ' 2>' lpvsid_quote(err)]);
msg = '';
if exist(err, 'file') == 2
  msg = fileread(err);
  delete(err);
end
lines = regexp(msg, '\r?\n', 'split');
lines = lines(~cellfun(@isempty, strtrim(lines)));
if status ~= 0
  if isempty(lines)
    error('lpvsid:cli', 'lpvsid: the binary exited with status %d and no message', status);
  end
  error('lpvsid:cli', '%s', lines{1});
end
for i = 1:numel(lines)
  if strncmpi(strtrim(lines{i}), 'warning', 7)
    warning('lpvsid:cli', '%s', lines{i});
  end
end
end
